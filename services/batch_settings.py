"""What a batch is run with — validated once, then stored with the batch so results can be explained."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field, field_validator

from pipeline.gates.thresholds import GateThresholds
from services.lifecycle import STAGES


class BatchSettings(BaseModel):
    model_config = ConfigDict(extra="forbid")

    gates: GateThresholds = Field(default_factory=GateThresholds)
    # Per-stage settings (sizes, seeds, budgets), keyed by lifecycle stage name.
    stages: dict[str, dict[str, Any]] = Field(default_factory=dict)
    seed: int = 0

    @field_validator("stages")
    @classmethod
    def _known_stages(cls, value: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
        unknown = sorted(set(value) - {s.value for s in STAGES})
        if unknown:
            raise ValueError(f"unknown stages {unknown}; stages are {[s.value for s in STAGES]}")
        _check_generator(value.get("generating", {}))
        return value

    def record(self) -> dict[str, Any]:
        """The JSON stored with the batch."""
        return self.model_dump(mode="json")


def _check_generator(settings: dict[str, Any]) -> None:
    """The generation stage's generator and, for Wan2.2, its settings (weights required)."""
    name = settings.get("generator", "sim")
    if name == "sim":
        return
    if name != "wan22":
        raise ValueError(f"stages.generating.generator must be sim or wan22, not {name!r}")
    from dataclasses import fields

    from pipeline.generation.wan import WanSettings

    wan = settings.get("wan")
    if not isinstance(wan, dict) or not wan.get("weights"):
        raise ValueError("stages.generating.wan needs at least {'weights': '/local/Wan2.2-I2V-A14B-Diffusers'}")
    unknown = sorted(set(wan) - {f.name for f in fields(WanSettings)})
    if unknown:
        raise ValueError(f"stages.generating.wan: unknown fields {unknown}")
    try:
        WanSettings(**wan)  # its own checks (frame count 4k + 1, size a multiple of 16)
    except TypeError as exc:
        raise ValueError(f"stages.generating.wan: {exc}") from None
