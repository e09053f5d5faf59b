"""What clients send."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from services.batch_settings import BatchSettings


class PromptSpec(BaseModel):
    model_config = ConfigDict(extra="forbid")

    text: str = Field(min_length=1, description="The motion prompt")
    instruction: str | None = Field(None, description="Spoken command, e.g. 'Sit down and wave your paw'")
    description: str | None = Field(None, description="Fine-grained description of the motion")

    @field_validator("text", "instruction", "description")
    @classmethod
    def _clean(cls, value: str | None) -> str | None:
        if value is None:
            return value
        if "\x00" in value:
            raise ValueError("must not contain NUL characters")
        return value.strip()

    def longest(self) -> int:
        return max(len(self.text), len(self.instruction or ""), len(self.description or ""))


class BatchCreate(BaseModel):
    """Explicit prompts, or `propose` N prompts with the configured proposer."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field("", max_length=200)
    prompts: list[PromptSpec | str] = Field(default_factory=list)
    propose: int | None = Field(None, ge=1, description="Ask the prompt proposer for this many prompts")
    candidates_per_prompt: int = Field(1, ge=1, le=16, description="Candidate motions per prompt (oversampling)")
    settings: BatchSettings = Field(default_factory=BatchSettings)

    @model_validator(mode="after")
    def _one_source(self) -> BatchCreate:
        if bool(self.prompts) == (self.propose is not None):
            raise ValueError("give either a non-empty 'prompts' list or 'propose', not both or neither")
        self.prompts = [PromptSpec(text=p) if isinstance(p, str) else p for p in self.prompts]
        return self

    def limit_errors(self, max_prompts: int, max_chars: int) -> list[str]:
        """Deployment limits (from the settings), checked by the route."""
        errors = []
        count = len(self.prompts) or (self.propose or 0)
        if count > max_prompts:
            errors.append(f"at most {max_prompts} prompts per batch, got {count}")
        long = [i for i, p in enumerate(self.prompts) if isinstance(p, PromptSpec) and p.longest() > max_chars]
        if long:
            errors.append(
                f"prompts {long[:10]} are longer than {max_chars} characters (at most {max_chars} characters)"
            )
        return errors
