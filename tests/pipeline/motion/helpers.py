"""Motions built by hand for the motion tests."""

from __future__ import annotations

import numpy as np

from pipeline import rotations as rot
from pipeline.motion import Motion


def standing(robot, frames: int = 50, fps: float = 50.0) -> Motion:
    return Motion(np.tile(robot.default_state(), (frames, 1)), fps, name="stand")


def spinning(robot, turns: float = 1.0, seconds: float = 4.0, fps: float = 50.0) -> Motion:
    """Turn in place about z at a constant rate, joints swinging sinusoidally."""
    t = np.arange(int(seconds * fps) + 1) / fps
    states = np.tile(robot.default_state(), (len(t), 1))
    yaw = 2 * np.pi * turns * t / seconds
    states[:, 3:7] = np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], axis=1)
    states[:, 8] += 0.3 * np.sin(2 * np.pi * t)
    return Motion(states, fps, name="spin")


def pitching(robot, amplitude: float = 0.3, seconds: float = 2.0, fps: float = 50.0) -> Motion:
    t = np.arange(int(seconds * fps) + 1) / fps
    states = np.tile(robot.default_state(), (len(t), 1))
    angle = amplitude * np.sin(2 * np.pi * t / seconds)
    states[:, 3:7] = rot.np_apply(rot.from_axis_angle, np.tile([0.0, 1.0, 0.0], (len(t), 1)), angle)
    states[:, 2] += 0.05 * np.sin(2 * np.pi * t / seconds)
    return Motion(states, fps, name="pitch")
