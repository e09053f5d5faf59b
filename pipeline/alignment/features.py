"""What the recogniser reads of a 19-D trajectory: per-frame features that do not depend on where the robot
stands or which way it faces when the clip starts.

| columns | feature                                                          |
|---------|------------------------------------------------------------------|
| 0–11    | joint angles (rad)                                               |
| 12–23   | joint speeds (rad/s, × 0.1)                                      |
| 24      | root height above its height at the start (m)                    |
| 25–27   | gravity in the body frame (roll and pitch)                       |
| 28–30   | root velocity in the heading frame: forward, left, up (m/s)      |
| 31      | yaw rate (rad/s)                                                 |
| 32–33   | sin and cos of the heading turned since the start                |
"""

from __future__ import annotations

import numpy as np

from pipeline import rotations as rot
from pipeline.motion.motion import Motion
from pipeline.motion.resample import resample
from pipeline.motion.velocity import linear_velocity

FEATURE_FPS = 25.0  # half the dataset's rate: every behaviour's fastest cycle (≈ 4 Hz) stays resolved
FEATURES = 34
START_S = 0.3  # the start height is the median over this first stretch
JOINT_SPEED_SCALE = 0.1


def heading(motion: Motion) -> np.ndarray:
    """(T,) the root's heading (rad, unwrapped: a full turn reads 2π), at the motion's own rate."""
    return np.unwrap(rot.np_apply(rot.yaw, motion.root_quat))


def trajectory_features(motion: Motion) -> np.ndarray:
    """(T, FEATURES) float32 at FEATURE_FPS."""
    m = resample(motion, FEATURE_FPS)
    fps = m.fps
    quat = m.root_quat
    down = np.tile([0.0, 0.0, -1.0], (m.num_frames, 1))
    gravity = rot.np_apply(rot.rotate_inverse, quat, down)
    yaw = heading(m)
    velocity = linear_velocity(m.root_pos, fps)
    c, s = np.cos(yaw), np.sin(yaw)
    forward = c * velocity[:, 0] + s * velocity[:, 1]
    left = -s * velocity[:, 0] + c * velocity[:, 1]
    start = max(1, round(START_S * fps))
    height = m.root_pos[:, 2] - np.median(m.root_pos[:start, 2])
    turned = yaw - yaw[0]
    columns = [
        m.joint_pos,
        JOINT_SPEED_SCALE * linear_velocity(m.joint_pos, fps),
        height[:, None],
        gravity,
        np.stack([forward, left, velocity[:, 2], linear_velocity(yaw, fps)], axis=1),
        np.stack([np.sin(turned), np.cos(turned)], axis=1),
    ]
    return np.concatenate(columns, axis=1).astype(np.float32)
