"""References no robot of this kind can perform, made on purpose: the tracking gate must reject each.

Every one starts and ends standing (the default pose) so that only its defect differs from a feasible clip:

- ``skating``: the legs frozen in the standing pose while the body slides sideways, feet on the floor;
- ``hovering``: all feet off the floor for a second while the body does not fall;
- ``high_jump``: a jump that obeys gravity but goes higher than the robot's motors can throw it;
- ``too_fast``: a feasible motion played so fast that its joints turn faster than their motors can.
"""

from __future__ import annotations

import math

import numpy as np

from pipeline.motion import Motion
from pipeline.robot.model import Robot

FPS = 50.0
GRAVITY = 9.81


def _standing(robot: Robot, seconds: float) -> np.ndarray:
    return np.repeat(robot.default_state()[None], round(seconds * FPS), axis=0)


def _smooth(n: int) -> np.ndarray:
    """0 → 1 over n frames with zero slope at both ends."""
    x = np.linspace(0.0, 1.0, n)
    return x * x * x * (x * (6 * x - 15) + 10)


def _clip(robot: Robot, middle: np.ndarray, name: str) -> Motion:
    stand = _standing(robot, 0.5)
    return Motion(np.concatenate([stand, middle, stand]), FPS, name=name)


def skating(robot: Robot, distance_m: float = 2.0, seconds: float = 1.5) -> Motion:
    states = _standing(robot, seconds)
    states[:, 1] += distance_m * _smooth(len(states))
    back = states[-1:].repeat(round(0.5 * FPS), axis=0)  # it stays where it slid to
    return Motion(np.concatenate([_standing(robot, 0.5), states, back]), FPS, name="skating")


def hovering(robot: Robot, rise_m: float = 0.15, seconds: float = 1.0) -> Motion:
    up = _standing(robot, 0.4)
    up[:, 2] += rise_m * _smooth(len(up))
    hold = up[-1:].repeat(round(seconds * FPS), axis=0)
    return _clip(robot, np.concatenate([up, hold, up[::-1]]), "hovering")


def high_jump(robot: Robot, height_m: float = 1.0) -> Motion:
    flight = 2 * math.sqrt(2 * height_m / GRAVITY)
    t = np.arange(round(flight * FPS) + 1) / FPS
    states = _standing(robot, len(t) / FPS)
    states[:, 2] += np.maximum(0.0, GRAVITY * flight / 2 * t - GRAVITY / 2 * t**2)
    return _clip(robot, states, "high_jump")


def too_fast(motion: Motion, factor: float = 8.0) -> Motion:
    """``motion`` played ``factor`` times faster: its joints turn ``factor`` times as fast."""
    frames = max(2, round((motion.num_frames - 1) / factor) + 1)
    source = np.linspace(0, motion.num_frames - 1, frames)
    states = np.stack([np.interp(source, np.arange(motion.num_frames), column) for column in motion.states.T], 1)
    states[:, 3:7] /= np.linalg.norm(states[:, 3:7], axis=1, keepdims=True)
    return Motion(states, motion.fps, name="too_fast")


def infeasible_set(robot: Robot, gesture: Motion) -> list[Motion]:
    """The four, the last from ``gesture`` (a feasible motion) played too fast."""
    return [skating(robot), hovering(robot), high_jump(robot), too_fast(gesture)]
