"""Fast gait-like sequences made procedurally: the poses of a running or turning dog, which the choreography
(gentle, on-prompt behaviours) never reaches — wide thigh swings, deeply folded knees in swing, bounding pitch,
faster cycles. Kinematic only (no contact plan): the body is set down so that its lowest landmark touches the
floor, which is what an image of a gait needs; a tracking reference needs the choreographer (a running one:
``pipeline.generation.choreography.runs``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from pipeline import rotations as rot
from pipeline.robot.kinematics import ForwardKinematics
from pipeline.robot.model import Robot

# Each leg's phase offset (fraction of a cycle), legs in the state's order FL, FR, RL, RR.
PATTERNS: dict[str, tuple[float, float, float, float]] = {
    "walk": (0.0, 0.5, 0.75, 0.25),
    "trot": (0.0, 0.5, 0.5, 0.0),
    "pace": (0.0, 0.5, 0.0, 0.5),
    "bound": (0.0, 0.0, 0.5, 0.5),
    "gallop": (0.0, 0.1, 0.6, 0.7),
    "pronk": (0.0, 0.0, 0.0, 0.0),
}


@dataclass(frozen=True)
class GaitSettings:
    fps: float = 50.0
    seconds: float = 2.0
    frequency_hz: tuple[float, float] = (1.2, 3.5)  # stride cycles per second
    swing_share: tuple[float, float] = (0.3, 0.6)  # of a cycle, each foot in the air
    thigh_swing: tuple[float, float] = (0.15, 0.7)  # rad, half the fore-aft swing
    knee_fold: tuple[float, float] = (0.2, 1.0)  # rad, extra calf flexion at mid-swing
    abduction: tuple[float, float] = (0.0, 0.25)  # rad, hip roll amplitude
    body_wave: tuple[float, float] = (0.0, 0.2)  # rad, pitch (bound, gallop) or roll (pace) at the cycle rate
    turn_rate: tuple[float, float] = (-2.0, 2.0)  # rad/s of heading


def gait_sequence(
    robot: Robot,
    rng: np.random.Generator,
    settings: GaitSettings = GaitSettings(),
    fk: ForwardKinematics | None = None,
    pattern: str | None = None,
) -> np.ndarray:
    """(T, 19) states of one gait: ``pattern`` (one of ``PATTERNS``, else at random) at random rate, amplitudes
    and heading."""
    fk = fk or ForwardKinematics(robot, dtype=torch.float64)
    n = max(2, round(settings.seconds * settings.fps))
    t = np.arange(n) / settings.fps
    name = pattern or list(PATTERNS)[rng.integers(len(PATTERNS))]
    frequency = rng.uniform(*settings.frequency_hz)
    swing = rng.uniform(*settings.swing_share)
    stand = robot.default_state()
    states = np.tile(stand, (n, 1))
    for leg, offset in enumerate(PATTERNS[name]):
        phase = (frequency * t + offset + rng.normal(scale=0.03)) % 1.0
        in_swing = phase < swing
        # Stance: the foot sweeps back under the body; swing: it is carried forward with the knee folded.
        sweep = np.where(in_swing, -np.cos(np.pi * phase / swing), np.cos(np.pi * (phase - swing) / (1 - swing)))
        fold = np.where(in_swing, np.sin(np.pi * phase / swing), 0.0)
        hip, thigh, calf = 7 + 3 * leg, 8 + 3 * leg, 9 + 3 * leg
        states[:, thigh] = stand[thigh] - rng.uniform(*settings.thigh_swing) * sweep
        states[:, calf] = stand[calf] - rng.uniform(*settings.knee_fold) * fold
        states[:, hip] = stand[hip] + rng.uniform(*settings.abduction) * np.sin(2 * np.pi * phase)
    lo, hi = robot.joint_limits.T
    states[:, 7:] = np.clip(states[:, 7:], lo, hi)
    wave = rng.uniform(*settings.body_wave) * np.sin(2 * np.pi * frequency * t)
    pitch = wave if name in ("bound", "gallop", "pronk") else 0.3 * wave
    roll = wave if name == "pace" else 0.3 * wave
    yaw = rng.uniform(-np.pi, np.pi) + rng.uniform(*settings.turn_rate) * t
    zero = np.zeros(n)
    tilt = rot.np_apply(rot.exp, np.stack([roll, pitch, zero], 1))  # in the heading frame
    states[:, 3:7] = rot.np_apply(rot.multiply, rot.np_apply(rot.exp, np.stack([zero, zero, yaw], 1)), tilt)
    states[:, :2] = rng.normal(scale=0.15, size=2)
    lowest = fk.landmarks(torch.tensor(states)).numpy()[..., 2].min(1)
    states[:, 2] += 0.02 - lowest  # the lowest landmark (a foot, mostly) at the foot's radius
    return states


def travelling(states: np.ndarray, speed: float, fps: float) -> np.ndarray:
    """A gait's (T, 19) states carried forward along their heading at ``speed`` m/s, from the origin: a running
    robot (the gaits themselves step in place)."""
    heading = rot.np_apply(rot.yaw, states[:, 3:7])
    moved = states.copy()
    moved[:, 0] = speed / fps * np.cumsum(np.cos(heading))
    moved[:, 1] = speed / fps * np.cumsum(np.sin(heading))
    return moved
