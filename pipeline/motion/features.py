"""Kinematic diversity features of a motion and their summary over a dataset (the paper's analysis).

| feature         | unit | meaning                                                                   |
|-----------------|------|---------------------------------------------------------------------------|
| duration        | s    | clip length                                                               |
| yaw_total       | deg  | total heading change, Σ |Δyaw| over frames                                |
| pitch_range     | deg  | max − min body pitch                                                      |
| root_z_range    | m    | max − min root height                                                     |
| static_ratio    | —    | share of frames where the robot is (nearly) still                         |
| fr_diff         | deg  | front–rear leg asymmetry: mean |front-leg mean − rear-leg mean| per joint |
| joint_std       | deg  | mean over the 12 joints of each joint angle's standard deviation          |
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np

from pipeline import rotations as rot
from pipeline.motion.motion import Motion
from pipeline.motion.velocity import angular_velocity, linear_velocity

# A frame counts as static when every joint moves slower than this and the root is nearly still.
STATIC_JOINT_SPEED = 0.2  # rad/s
STATIC_ROOT_SPEED = 0.05  # m/s
STATIC_ROOT_TURN = 0.1  # rad/s


@dataclass(frozen=True)
class MotionFeatures:
    name: str
    frames: int
    fps: float
    duration: float
    yaw_total: float
    pitch_range: float
    root_z_range: float
    static_ratio: float
    fr_diff: float
    joint_std: float

    def as_dict(self) -> dict[str, float | str | int]:
        return asdict(self)


NUMERIC_FEATURES = tuple(f.name for f in fields(MotionFeatures) if f.name not in ("name", "frames", "fps"))


def motion_features(motion: Motion) -> MotionFeatures:
    yaw = np.unwrap(rot.np_apply(rot.yaw, motion.root_quat))
    pitch = rot.np_apply(rot.pitch, motion.root_quat)
    joint_speed = np.abs(linear_velocity(motion.joint_pos, motion.fps)).max(axis=1)
    root_speed = np.linalg.norm(linear_velocity(motion.root_pos, motion.fps), axis=1)
    turn_rate = np.linalg.norm(angular_velocity(motion.root_quat, motion.fps), axis=1)
    static = (joint_speed < STATIC_JOINT_SPEED) & (root_speed < STATIC_ROOT_SPEED) & (turn_rate < STATIC_ROOT_TURN)
    legs = motion.joint_pos.reshape(-1, 4, 3)  # FL, FR, RL, RR × hip, thigh, calf
    front, rear = legs[:, :2].mean(axis=1), legs[:, 2:].mean(axis=1)
    return MotionFeatures(
        name=motion.name,
        frames=motion.num_frames,
        fps=motion.fps,
        duration=motion.duration,
        yaw_total=float(np.degrees(np.abs(np.diff(yaw)).sum())),
        pitch_range=float(np.degrees(pitch.max() - pitch.min())),
        root_z_range=float(np.ptp(motion.root_pos[:, 2])),
        static_ratio=float(static.mean()),
        fr_diff=float(np.degrees(np.abs(front - rear).mean())),
        joint_std=float(np.degrees(motion.joint_pos.std(axis=0).mean())),
    )


@dataclass(frozen=True)
class FeatureSummary:
    count: int
    total_duration: float
    mean: dict[str, float]
    std: dict[str, float]
    min: dict[str, float]
    max: dict[str, float]

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


def summarize(features: list[MotionFeatures]) -> FeatureSummary:
    if not features:
        empty = dict.fromkeys(NUMERIC_FEATURES, float("nan"))
        return FeatureSummary(0, 0.0, empty, dict(empty), dict(empty), dict(empty))
    table = np.array([[getattr(f, k) for k in NUMERIC_FEATURES] for f in features], dtype=np.float64)

    def column(values: np.ndarray) -> dict[str, float]:
        return {k: float(v) for k, v in zip(NUMERIC_FEATURES, values, strict=True)}

    return FeatureSummary(
        count=len(features),
        total_duration=float(table[:, NUMERIC_FEATURES.index("duration")].sum()),
        mean=column(table.mean(axis=0)),
        std=column(table.std(axis=0)),
        min=column(table.min(axis=0)),
        max=column(table.max(axis=0)),
    )
