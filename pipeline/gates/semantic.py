"""Semantic gate: does the recovered trajectory, re-rendered, look like the video it came from?

Re-render the trajectory (one state per video frame) in MuJoCo under the clip's camera, take every
n-th frame of both, embed them and compare: passes when the mean cosine similarity reaches the threshold.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import ConfigDict

from pipeline.devices import check_device
from pipeline.gates.decision import GateDecision
from pipeline.gates.embedders import ImageEmbedder
from pipeline.generation.render import SceneRenderer
from pipeline.robot.camera import Camera
from pipeline.robot.model import Robot

# Compared frames in the worst-window score (1 s at 24 fps, every 4th frame): where in a clip the re-render
# departs from the video. A score, not a criterion: on the calibration corpus it did not separate a resized
# limb from good clips (bench/README.md, "The semantic gate's worst second").
WINDOW = 6


@dataclass(frozen=True)
class SemanticSettings:
    """The semantic stage's settings for a batch: ``silhouette`` (built in) or the name of a CLIP model the
    deployment registers (``UNIMO_MODELS``); its similarity threshold is a gate threshold."""

    __pydantic_config__ = ConfigDict(extra="forbid")

    embedder: str = "silhouette"
    device: str = "auto"

    def __post_init__(self) -> None:
        check_device(self.device)

    @property
    def builtin(self) -> bool:
        return self.embedder == "silhouette"


def rerender(robot: Robot, states: np.ndarray, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """Frames of ``states`` and the background plate, both under ``camera``."""
    with SceneRenderer(robot, camera) as renderer:
        return np.stack([renderer.render(s) for s in states]), renderer.background()


def frame_similarity(
    embedder: ImageEmbedder, source: np.ndarray, rendered: np.ndarray, background: np.ndarray | None
) -> np.ndarray:
    """Cosine similarity of each pair of frames (N,)."""
    return (embedder.embed(source, background) * embedder.embed(rendered, background)).sum(-1)


def worst_window(similarity: np.ndarray, window: int) -> float:
    """The lowest mean of ``window`` consecutive compared frames (the whole clip's mean if it is shorter)."""
    if len(similarity) <= window:
        return float(similarity.mean())
    return float(np.lib.stride_tricks.sliding_window_view(similarity, window).mean(-1).min())


def semantic_gate(
    robot: Robot,
    frames: np.ndarray,
    states: np.ndarray,
    camera: Camera,
    embedder: ImageEmbedder,
    threshold: float | None = None,
    stride: int = 4,
) -> GateDecision:
    """``frames``: the source video (T, H, W, 3); ``states``: the trajectory at the video's rate (T, 19)."""
    if len(states) != len(frames):
        return GateDecision(False, {}, f"trajectory has {len(states)} frames, the video {len(frames)}")
    if not np.isfinite(states).all():
        return GateDecision(False, {}, "trajectory is not finite (NaN or inf)")
    threshold = embedder.default_threshold if threshold is None else threshold
    picked = np.arange(0, len(frames), stride)
    rendered, background = rerender(robot, states[picked], camera)
    similarity = frame_similarity(embedder, frames[picked], rendered, background)
    mean = float(similarity.mean())
    scores = {
        "similarity": mean,
        "min_frame_similarity": float(similarity.min()),
        "min_window_similarity": worst_window(similarity, WINDOW),
        "threshold": threshold,
        "frames_compared": float(len(picked)),
    }
    if mean < threshold:
        worst = int(picked[int(np.argmin(similarity))])
        return GateDecision(
            False,
            scores,
            f"re-render does not match the video: similarity {mean:.3f} < {threshold:.3f} ({embedder.name}; "
            f"worst at frame {worst}, {similarity.min():.3f})",
        )
    return GateDecision(True, scores, f"similarity {mean:.3f} ≥ {threshold:.3f} ({embedder.name})")
