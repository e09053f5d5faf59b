"""Finite-difference velocities of trajectories sampled at a fixed rate (central differences inside,
one-sided at the ends). Angular velocities are taken on SO(3) and expressed in the world frame."""

from __future__ import annotations

import numpy as np

from pipeline import rotations as rot
from pipeline.motion.motion import Motion


def linear_velocity(values: np.ndarray, fps: float) -> np.ndarray:
    """d/dt of (T, ...) samples; zeros for a single frame."""
    values = np.asarray(values, dtype=np.float64)
    if len(values) < 2:
        return np.zeros_like(values)
    return np.gradient(values, 1.0 / fps, axis=0)


def angular_velocity(quat: np.ndarray, fps: float) -> np.ndarray:
    """World-frame angular velocity (T, ..., 3) of unit quaternions (T, ..., 4), w x y z."""
    quat = np.asarray(quat, dtype=np.float64)
    if len(quat) < 2:
        return np.zeros((*quat.shape[:-1], 3))
    nxt = np.concatenate([quat[1:], quat[-1:]], axis=0)
    prv = np.concatenate([quat[:1], quat[:-1]], axis=0)
    span = np.full(len(quat), 2.0)
    span[0] = span[-1] = 1.0
    # q_next = Δ ⊗ q_prev with Δ a world-frame rotation: ω = log(Δ) / Δt.
    delta = rot.np_apply(lambda a, b: rot.log(rot.multiply(a, rot.conjugate(b))), nxt, prv)
    return delta / (span.reshape(-1, *([1] * (quat.ndim - 1))) / fps)


def joint_velocity(motion: Motion) -> np.ndarray:
    return linear_velocity(motion.joint_pos, motion.fps)


def root_linear_velocity(motion: Motion) -> np.ndarray:
    return linear_velocity(motion.root_pos, motion.fps)


def root_angular_velocity(motion: Motion) -> np.ndarray:
    return angular_velocity(motion.root_quat, motion.fps)
