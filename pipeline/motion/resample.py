"""Change a motion's frame rate: positions and joints by linear interpolation, rotations by slerp."""

from __future__ import annotations

import numpy as np

from pipeline import rotations as rot
from pipeline.motion.motion import Motion, MotionError


def sample_times(duration: float, fps: float) -> np.ndarray:
    """Frame times 0, 1/fps, ... up to the clip's last instant (never past it)."""
    count = int(np.floor(duration * fps + 1e-9)) + 1
    return np.arange(count) / fps


def interpolate(motion: Motion, times: np.ndarray) -> np.ndarray:
    """States (len(times), 19) of `motion` at arbitrary times (s), clamped to the clip."""
    t = np.clip(np.asarray(times, dtype=np.float64) * motion.fps, 0.0, motion.num_frames - 1)
    lo = np.floor(t).astype(int)
    hi = np.minimum(lo + 1, motion.num_frames - 1)
    w = (t - lo)[:, None]
    s = motion.states
    linear = (1 - w) * s[lo] + w * s[hi]
    quat = rot.np_apply(rot.slerp, s[lo, 3:7], s[hi, 3:7], w[:, 0])
    linear[:, 3:7] = quat
    return linear


def resample(motion: Motion, fps: float) -> Motion:
    if not fps > 0:
        raise MotionError(f"target fps must be positive, got {fps}")
    if abs(fps - motion.fps) < 1e-9:
        return motion
    return motion.with_states(interpolate(motion, sample_times(motion.duration, fps)), fps=fps)
