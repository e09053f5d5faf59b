"""Geometric gate: does the fitted robot land on the detected landmarks, and is the trajectory sane?

Passes when the per-clip mean reprojection error is below the limit and no frame exceeds the
per-frame limit. A frame the extraction could not see (error unknown, inf) fails the clip; so does a
trajectory that is not finite or that explodes (flies off, spins or whips faster than a robot can), and a
clip whose detected landmarks jump from one frame to the next far more than in the frames beside it (frames
dropped, or a cut): time skipped there, so the motion the fit joins across it is not the one performed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import ConfigDict

from pipeline.gates.decision import GateDecision
from pipeline.motion.velocity import angular_velocity


@dataclass(frozen=True)
class Plausibility:
    """The geometric stage's trajectory sanity limits (its reprojection limits are gate thresholds)."""

    __pydantic_config__ = ConfigDict(extra="forbid")

    max_root_height_m: float = 1.5
    min_root_height_m: float = -0.05
    max_root_speed: float = 6.0  # m/s
    max_root_rate: float = 30.0  # rad/s
    max_joint_speed: float = 40.0  # rad/s
    # A jump: from one frame to the next, landmarks move this many times more than in any of the ``jump_window``
    # moves before and after (a fast gait at 24 fps alternates long and short moves, so one neighbour each side
    # is not enough; good clips stay under 2.8 with three, bench/README.md) …
    max_jump_ratio: float = 4.0
    jump_window: int = 3
    jump_landmarks: int = 5  # … counted at the landmark with this rank (one or two detector slips are no jump)
    jump_floor_px: float = 1.0  # moves below this are the detector's noise, not motion


def trajectory_check(states: np.ndarray, fps: float, limits: Plausibility = Plausibility()) -> GateDecision:
    """``states`` (T, 19) at ``fps``: finite, unit root quaternions, within a robot's reach and speed."""
    states = np.asarray(states, dtype=np.float64)
    if states.ndim != 2 or states.shape[1] != 19 or len(states) == 0:
        return GateDecision(False, {}, f"trajectory must be (T, 19) states, got {states.shape}")
    if not np.isfinite(states).all():
        bad = int(np.argmax(~np.isfinite(states).all(axis=1)))
        return GateDecision(False, {}, f"trajectory is not finite (NaN or inf from frame {bad})")
    norms = np.linalg.norm(states[:, 3:7], axis=1)
    if np.abs(norms - 1).max() > 1e-3:
        return GateDecision(False, {}, f"root quaternion of frame {int(np.argmax(np.abs(norms - 1)))} is not unit")
    height = states[:, 2]
    root_speed = np.linalg.norm(np.diff(states[:, :3], axis=0), axis=1) * fps
    joint_speed = np.abs(np.diff(states[:, 7:], axis=0)).max(axis=1, initial=0.0) * fps
    rate = np.linalg.norm(angular_velocity(states[:, 3:7], fps), axis=1)
    scores = {
        "max_root_height_m": float(height.max()),
        "min_root_height_m": float(height.min()),
        "max_root_speed": float(root_speed.max(initial=0.0)),
        "max_root_rate": float(rate.max(initial=0.0)),
        "max_joint_speed": float(joint_speed.max(initial=0.0)),
    }
    problems = []
    if height.max() > limits.max_root_height_m or height.min() < limits.min_root_height_m:
        problems.append(f"root height leaves [{limits.min_root_height_m}, {limits.max_root_height_m}] m")
    if scores["max_root_speed"] > limits.max_root_speed:
        problems.append(f"root moves at {scores['max_root_speed']:.1f} m/s")
    if scores["max_root_rate"] > limits.max_root_rate:
        problems.append(f"root turns at {scores['max_root_rate']:.0f} rad/s")
    if scores["max_joint_speed"] > limits.max_joint_speed:
        problems.append(f"a joint moves at {scores['max_joint_speed']:.0f} rad/s")
    if problems:
        return GateDecision(False, scores, "trajectory explodes: " + ", ".join(problems))
    return GateDecision(True, scores)


def jump_ratios(keypoints: np.ndarray, confidences: np.ndarray, limits: Plausibility = Plausibility()) -> np.ndarray:
    """Per move from frame t to t+1 (T-1,; 0 near the ends): how many times more the landmarks move in it than in
    the largest of the ``jump_window`` moves before it and after it, at the ``jump_landmarks``-th largest such
    ratio over the landmarks seen (confidence > 0) in every frame of the window."""
    keypoints, seen = np.asarray(keypoints, dtype=np.float64), np.asarray(confidences) > 0
    w = limits.jump_window
    ratios = np.zeros(max(len(keypoints) - 1, 0))
    if len(ratios) < 2 * w + 1:
        return ratios
    move = np.linalg.norm(np.diff(keypoints, axis=0), axis=-1)  # (T-1, K)
    windows = np.lib.stride_tricks.sliding_window_view(move, 2 * w + 1, axis=0)  # (T-1-2w, K, 2w+1)
    beside = np.maximum(np.delete(windows, w, axis=-1).max(-1), limits.jump_floor_px)
    valid = np.lib.stride_tricks.sliding_window_view(seen, 2 * w + 2, axis=0).all(-1)
    ratio = np.where(valid, windows[..., w] / beside, 0.0)
    rank = min(limits.jump_landmarks, ratio.shape[1])
    ratios[w:-w] = -np.sort(-ratio, axis=1)[:, rank - 1]
    return ratios


def continuity_check(
    keypoints: np.ndarray, confidences: np.ndarray, limits: Plausibility = Plausibility()
) -> GateDecision:
    """Rejects a clip with a frame-to-frame jump of the landmarks (``jump_ratios`` over ``max_jump_ratio``)."""
    ratios = jump_ratios(keypoints, confidences, limits)
    worst = int(np.argmax(ratios)) if ratios.size else 0
    scores = {"max_jump_ratio": float(ratios.max(initial=0.0))}
    if scores["max_jump_ratio"] > limits.max_jump_ratio:
        return GateDecision(
            False,
            scores,
            f"the landmarks jump {scores['max_jump_ratio']:.1f}× their motion around it from frame {worst} to "
            f"{worst + 1} (> {limits.max_jump_ratio:g}×): frames dropped or a cut",
        )
    return GateDecision(True, scores)


def geometric_gate(
    reprojection_px: np.ndarray,
    states: np.ndarray,
    fps: float,
    keypoints: np.ndarray,
    confidences: np.ndarray,
    mean_limit_px: float = 20.0,
    frame_limit_px: float = 100.0,
    limits: Plausibility = Plausibility(),
) -> GateDecision:
    """``reprojection_px``: per video frame, the fit's confidence-weighted error (inf where unseen);
    ``states``: the fitted trajectory at ``fps``; ``keypoints`` (T, K, 2) and ``confidences`` (T, K): the
    detected landmarks the fit saw (confidence 0: not used)."""
    err = np.asarray(reprojection_px, dtype=np.float64)
    unseen = ~np.isfinite(err)
    seen = err[~unseen]
    scores = {
        "reprojection_mean_px": float(seen.mean()) if seen.size else float("inf"),
        "reprojection_max_px": float(seen.max()) if seen.size else float("inf"),
        "unseen_frames": float(unseen.sum()),
    }
    checks = [trajectory_check(states, fps, limits), continuity_check(keypoints, confidences, limits)]
    if unseen.any():
        checks.append(
            GateDecision(False, scores, f"robot not found in {unseen.sum()} frames (first at {int(np.argmax(unseen))})")
        )
    elif scores["reprojection_mean_px"] >= mean_limit_px:
        checks.append(
            GateDecision(
                False, scores, f"mean reprojection error {scores['reprojection_mean_px']:.1f} px ≥ {mean_limit_px:g} px"
            )
        )
    elif scores["reprojection_max_px"] >= frame_limit_px:
        worst = int(np.argmax(err))
        checks.append(
            GateDecision(
                False,
                scores,
                f"frame {worst} reprojection error {scores['reprojection_max_px']:.1f} px ≥ {frame_limit_px:g} px",
            )
        )
    else:
        checks.append(
            GateDecision(
                True,
                scores,
                f"reprojection mean {scores['reprojection_mean_px']:.1f} px, "
                f"max {scores['reprojection_max_px']:.1f} px",
            )
        )
    return GateDecision.combine(checks)
