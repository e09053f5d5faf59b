"""Import of AMP-style JSON clips (AI4Animation dog capture retargeted to the Go2).

Each frame has 61 floats: root position (3), root quaternion **x y z w** (4), 12 joint angles, foot
positions (12), root linear velocity (3), root angular velocity (3), joint velocities (12) and foot
velocities (12). The joint order is FL, FR, RL, RR × (hip, thigh, calf), the same as ours; foot
positions are in the root body's frame, in FL, FR, RL, RR order. We checked both against our forward
kinematics (feet agree within 2 mm: the file's foot point sits 2 mm ahead of our foot sphere centre),
see tests/pipeline/motion/test_formats.py. Only positions are imported; velocities are re-derived.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pipeline import rotations as rot
from pipeline.motion.motion import Motion, MotionError

FRAME_WIDTH = 61
FOOT_SLICE = slice(19, 31)


def load_frames(path: str | Path) -> tuple[np.ndarray, float]:
    try:
        data = json.loads(Path(path).read_text())
        frames = np.asarray(data["Frames"], dtype=np.float64)
        frame_duration = float(data["FrameDuration"])
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
        raise MotionError(f"{path}: not an AMP motion JSON: {exc}") from exc
    if frames.ndim != 2 or frames.shape[1] != FRAME_WIDTH:
        raise MotionError(f"{path}: frames must have {FRAME_WIDTH} floats each, got {frames.shape}")
    if frame_duration <= 0:
        raise MotionError(f"{path}: FrameDuration must be positive")
    return frames, frame_duration


def read_ai4animation(path: str | Path) -> Motion:
    frames, frame_duration = load_frames(path)
    quat = rot.np_apply(rot.xyzw_to_wxyz, frames[:, 3:7])
    return Motion.from_parts(
        frames[:, 0:3],
        quat,
        frames[:, 7:19],
        1.0 / frame_duration,
        name=Path(path).stem,
        meta={"source_format": "ai4animation", "source": Path(path).name},
    )


def foot_positions_local(path: str | Path) -> np.ndarray:
    """The file's own foot positions (T, 4, 3), root frame — for checking the import."""
    frames, _ = load_frames(path)
    return frames[:, FOOT_SLICE].reshape(-1, 4, 3)
