"""The generation stage's settings for a batch: which generator films the prompt, and how."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from pydantic import ConfigDict

from pipeline.generation.defects import DefectSettings
from pipeline.generation.wan import WanSettings


@dataclass(frozen=True)
class GenerationSettings:
    __pydantic_config__ = ConfigDict(extra="forbid")

    generator: Literal["sim", "wan22"] = "sim"
    # sim: the canonical camera at this share of its size (the same view; quick runs use 0.5).
    resolution_scale: float = 1.0
    wan: WanSettings | None = None  # wan22's settings (its defaults when the generator is wan22)
    # sim: the share of clips filmed with each defect (pipeline.generation.defects), to emulate a video model
    defects: DefectSettings = field(default_factory=DefectSettings)

    def __post_init__(self) -> None:
        if not 0.1 <= self.resolution_scale <= 1.0:
            raise ValueError("resolution_scale must be in [0.1, 1]")
        if self.generator == "sim" and self.wan is not None:
            raise ValueError("'wan' settings are for the wan22 generator; this batch uses sim")
        if self.generator == "wan22" and self.defects.rates:
            raise ValueError("'defects' are filmed by the sim generator; wan22 makes its own")
        if self.generator == "wan22":
            if self.resolution_scale != 1.0:
                raise ValueError("wan22 films at wan.width × wan.height; resolution_scale is for sim")
            if self.wan is None:
                object.__setattr__(self, "wan", WanSettings())  # resolved: the record shows what runs
