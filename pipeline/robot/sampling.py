"""Random robot states for tests and benchmarks: any root pose, joints uniform inside their limits."""

from __future__ import annotations

import numpy as np

from pipeline.robot.model import Robot


def random_states(robot: Robot, count: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    states = np.zeros((count, 19))
    states[:, :3] = rng.normal(scale=0.5, size=(count, 3))
    quat = rng.normal(size=(count, 4))
    states[:, 3:7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    states[:, 7:] = rng.uniform(robot.joint_limits[:, 0], robot.joint_limits[:, 1], size=(count, 12))
    return states
