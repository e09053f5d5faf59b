"""What clients send."""

from __future__ import annotations

import math
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from pipeline.prompts.proposal import BehaviourCall, Proposal
from services.batch_settings import BatchSettings
from services.imports import VideoImportError, VideoIn, camera_of
from services.presets import PRESETS, PresetName, with_preset

MAX_DEPTH = 32  # nesting of a request body; settings need 6
MAX_SAFE_INT = 2**53  # JSON numbers beyond it are not exact in most clients


def plain_json_problem(data: Any, path: str = "", depth: int = 0) -> str | None:
    """Why a decoded JSON body cannot be stored as it is, or None: too deep, a NaN or infinite or huge
    number, a string with NUL or a lone surrogate (neither fits PostgreSQL text or UTF-8)."""
    if depth > MAX_DEPTH:
        return f"{path or 'body'}: nested deeper than {MAX_DEPTH} levels"
    if isinstance(data, dict):
        for key, value in data.items():
            where = f"{path}.{key}" if path else str(key)
            problem = plain_json_problem(key, where, depth + 1) or plain_json_problem(value, where, depth + 1)
            if problem:
                return problem
    elif isinstance(data, list):
        for i, value in enumerate(data):
            if problem := plain_json_problem(value, f"{path}[{i}]", depth + 1):
                return problem
    elif isinstance(data, float) and not math.isfinite(data):
        return f"{path}: NaN and Infinity are not numbers here"
    elif isinstance(data, int) and not isinstance(data, bool) and abs(data) > MAX_SAFE_INT:
        return f"{path}: {MAX_SAFE_INT} is the largest number accepted"
    elif isinstance(data, str):
        if "\x00" in data:
            return f"{path}: NUL characters are not accepted"
        try:
            data.encode("utf-8")
        except UnicodeEncodeError:
            return f"{path}: not valid Unicode (a lone surrogate)"
    return None


class PromptSpec(BaseModel):
    """A prompt as written; every text reaches the generator and the dataset unchanged."""

    model_config = ConfigDict(extra="forbid")

    text: str = Field(min_length=1, description="The motion prompt")
    generation_prompt: str | None = Field(None, description="The structured prompt for the video model")
    instruction: str | None = Field(None, description="Spoken command, e.g. 'Sit down and wave your paw'")
    description: str | None = Field(None, description="Fine-grained description of the motion")
    behaviours: list[BehaviourCall] = Field(
        default_factory=list, description="A program of the built-in vocabulary (only the sim generator needs one)"
    )
    video: str | None = Field(
        None,
        description="A clip this prompt brings instead of generating one: its artifact key (from POST /uploads, or "
        "the operator's imports/…). Its motion starts at the first stage after generation",
    )
    camera: dict[str, Any] | None = Field(
        None, description="The camera that filmed `video` (width, height, fovy, position, rotation); default: the "
        "robot's canonical camera at the clip's resolution",
    )  # fmt: skip

    @field_validator("text", "generation_prompt", "instruction", "description")
    @classmethod
    def _clean(cls, value: str | None) -> str | None:
        return value if value is None else value.strip()

    @field_validator("text")
    @classmethod
    def _not_blank(cls, value: str) -> str:
        if not value:
            raise ValueError("must not be blank")
        return value

    @model_validator(mode="after")
    def _camera_needs_video(self) -> PromptSpec:
        if self.camera is not None:
            if self.video is None:
                raise ValueError("'camera' describes a 'video': give both or neither")
            try:
                camera_of(self.camera)
            except VideoImportError as exc:
                raise ValueError(f"camera: {exc}") from None
        return self

    def video_in(self) -> VideoIn | None:
        if self.video is None:
            return None
        return VideoIn(self.video, None if self.camera is None else camera_of(self.camera))

    def longest(self) -> int:
        texts = (self.text, self.generation_prompt, self.instruction, self.description)
        return max(len(t or "") for t in texts)

    def proposal(self) -> Proposal:
        texts = (self.generation_prompt, self.description, self.instruction)
        return Proposal.written(self.text, *texts, tuple(self.behaviours))


class BatchCreate(BaseModel):
    """Explicit prompts, or `propose` N prompts with the configured proposer."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field("", max_length=200)
    prompts: list[PromptSpec] = Field(default_factory=list, description="Prompts, as text or PromptSpec objects")
    propose: int | None = Field(None, ge=1, description="Ask the prompt proposer for this many prompts")
    candidates_per_prompt: int = Field(1, ge=1, le=16, description="Candidate motions per prompt (oversampling)")
    preset: PresetName | None = Field(None, description="Named settings under this batch's own (quick, cpu)")
    settings: BatchSettings = Field(default_factory=BatchSettings)

    @model_validator(mode="before")
    @classmethod
    def _apply_preset(cls, data: Any) -> Any:
        """Only plain, storable JSON; then the preset's settings under the batch's own, before either is
        validated."""
        if problem := plain_json_problem(data):
            raise ValueError(problem)
        if isinstance(data, dict) and isinstance(data.get("preset"), str) and data["preset"] in PRESETS:
            own = data.get("settings") or {}
            if isinstance(own, dict):
                data = {**data, "settings": with_preset(data["preset"], own)}
        return data

    @field_validator("prompts", mode="before")
    @classmethod
    def _texts(cls, value: Any) -> Any:
        return [{"text": p} if isinstance(p, str) else p for p in value] if isinstance(value, list) else value

    @model_validator(mode="after")
    def _one_source(self) -> BatchCreate:
        if bool(self.prompts) == (self.propose is not None):
            raise ValueError("give either a non-empty 'prompts' list or 'propose', not both or neither")
        return self

    def proposals(self) -> list[Proposal]:
        return [p.proposal() for p in self.prompts]

    def videos(self) -> list[VideoIn | None]:
        """Beside ``proposals()``: the clip each prompt brings, or None."""
        return [p.video_in() for p in self.prompts]

    def limit_errors(self, max_prompts: int, max_chars: int) -> list[str]:
        """Deployment limits (from the settings), checked by the route."""
        errors = []
        count = len(self.prompts) or (self.propose or 0)
        if count > max_prompts:
            errors.append(f"at most {max_prompts} prompts per batch, got {count}")
        long = [i for i, p in enumerate(self.prompts) if p.longest() > max_chars]
        if long:
            errors.append(
                f"prompts {long[:10]} are longer than {max_chars} characters (at most {max_chars} characters)"
            )
        return errors
