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
        return value

    def record(self) -> dict[str, Any]:
        """The JSON stored with the batch."""
        return self.model_dump(mode="json")
