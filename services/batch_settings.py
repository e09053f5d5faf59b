"""What a batch is run with: one typed settings object per stage, validated once at submission and
recorded resolved (defaults included) with the batch, so that every result can be explained later.

Unknown keys are refused at every level, and so is anything that looks like a secret: keys, URLs and paths
belong to the deployment (``services.settings``), which batches cite by name.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, model_validator

from pipeline.alignment.gate import AlignmentSettings
from pipeline.extraction.extract import ExtractionSettings
from pipeline.gates.embedders import calibrated_threshold
from pipeline.gates.geometric import Plausibility
from pipeline.gates.screening import ScreeningSettings
from pipeline.gates.semantic import SemanticSettings
from pipeline.gates.thresholds import GateThresholds
from pipeline.generation.settings import GenerationSettings
from pipeline.tracking.config import TrackingSettings
from services.secret_keys import secret_paths
from workers.deployment import Deployment, UnknownName


class SettingsError(ValueError):
    """Batch settings that cannot run here; the message starts with the settings path."""


class StageSettings(BaseModel):
    """One typed field per lifecycle stage (the product's stage specs declare the same types)."""

    model_config = ConfigDict(extra="forbid")

    generating: GenerationSettings = Field(default_factory=GenerationSettings)
    screening: ScreeningSettings = Field(default_factory=ScreeningSettings)
    extracting: ExtractionSettings = Field(default_factory=ExtractionSettings)
    semantic_gate: SemanticSettings = Field(default_factory=SemanticSettings)
    geometric_gate: Plausibility = Field(default_factory=Plausibility)
    alignment_gate: AlignmentSettings = Field(default_factory=AlignmentSettings)
    tracking: TrackingSettings = Field(default_factory=TrackingSettings)


class BatchSettings(BaseModel):
    model_config = ConfigDict(extra="forbid")

    robot: str = Field("go2", description="The robot, by the name the deployment gives it (built in: go2)")
    seed: int = Field(0, ge=0, le=2**31 - 1)
    gates: GateThresholds = Field(default_factory=GateThresholds)
    stages: StageSettings = Field(default_factory=StageSettings)

    @model_validator(mode="before")
    @classmethod
    def _no_secrets(cls, data: Any) -> Any:
        if paths := secret_paths(data):
            raise ValueError(
                f"{paths[0]}: batch settings never carry secrets; configure credentials on the server "
                "(UNIMO_ENDPOINTS) and name the endpoint here"
            )
        return data

    def resolved(self, deployment: Deployment) -> BatchSettings:
        """Check every name against the deployment and fill what depends on other settings (the semantic
        threshold of the chosen embedder); SettingsError names the first problem's path."""
        s = self.stages
        names: list[tuple[str, Any]] = [
            ("robot", lambda: deployment.robot(self.robot)),
            ("stages.extracting.model", lambda: deployment.keypoint_model(s.extracting.model)),
        ]
        if not s.semantic_gate.builtin:
            names.append(("stages.semantic_gate.embedder", lambda: deployment.clip_model(s.semantic_gate.embedder)))
        if s.screening.vlm is not None:
            names.append(("stages.screening.vlm.endpoint", lambda: deployment.endpoint(s.screening.vlm.endpoint)))
        if s.alignment_gate.vlm is not None:
            names.append(
                ("stages.alignment_gate.vlm.endpoint", lambda: deployment.endpoint(s.alignment_gate.vlm.endpoint))
            )
        else:
            names.append(
                ("stages.alignment_gate.recogniser", lambda: deployment.recogniser_model(s.alignment_gate.recogniser))
            )
        wan = s.generating.wan
        if s.generating.generator == "wan22" and wan is not None:
            names.append(("stages.generating.wan.model", lambda: deployment.wan_model(wan.model)))
            if wan.lora is not None:
                names.append(("stages.generating.wan.lora", lambda: deployment.wan_lora(wan.lora)))
        for path, look_up in names:
            try:
                look_up()
            except UnknownName as exc:
                raise SettingsError(f"{path}: {exc}") from None
        gates = self.gates
        if gates.semantic_min_similarity is None:
            gates = replace(gates, semantic_min_similarity=calibrated_threshold(s.semantic_gate.builtin))
        return self.model_copy(update={"gates": gates})

    def record(self) -> dict[str, Any]:
        """The JSON stored with the batch."""
        return self.model_dump(mode="json")


def merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """``override`` on top of ``base``, nested mappings merged key by key."""
    out = dict(base)
    for key, value in override.items():
        out[key] = merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out
