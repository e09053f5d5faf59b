"""Gate thresholds — the paper's numbers, in one place.

| gate      | passes when                                                   | paper |
|-----------|---------------------------------------------------------------|-------|
| semantic  | mean cosine(re-render, source) over every 4th frame ≥ 0.85    | CLIP  |
| geometric | per-clip mean reprojection < 20 px and max-frame < 100 px     |       |
| tracking  | a reference the robot can do (``feasibility``), and a policy   |       |
|           | that performs it within error limits (``tracking``)            |       |

The semantic threshold is per embedder: unset, the embedder's calibrated one is used (0.85 for CLIP). The
tracking gate's limits are tables of their own (``pipeline.tracking.criteria``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pydantic import ConfigDict

from pipeline.tracking.criteria import FeasibilityLimits, TrackingCriteria


@dataclass(frozen=True)
class GateThresholds:
    __pydantic_config__ = ConfigDict(extra="forbid")  # unknown threshold names are errors at the boundary

    semantic_min_similarity: float | None = None  # None: the embedder's calibrated threshold
    semantic_frame_stride: int = 4
    reprojection_mean_max_px: float = 20.0
    reprojection_frame_max_px: float = 100.0
    feasibility: FeasibilityLimits = field(default_factory=FeasibilityLimits)
    tracking: TrackingCriteria = field(default_factory=TrackingCriteria)

    def __post_init__(self) -> None:
        if self.semantic_min_similarity is not None and not -1.0 <= self.semantic_min_similarity <= 1.0:
            raise ValueError("semantic_min_similarity must be a cosine similarity in [-1, 1]")
        if self.semantic_frame_stride < 1:
            raise ValueError("semantic_frame_stride must be ≥ 1")
        if self.reprojection_mean_max_px <= 0 or self.reprojection_frame_max_px <= 0:
            raise ValueError("reprojection limits must be positive")
