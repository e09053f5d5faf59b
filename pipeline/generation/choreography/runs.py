"""Runs: the robot trotting or pacing across the floor at a dog's speeds (0.5–2 m/s), straight or turning, feet
planted as the choreographer plants them. No filmed behaviour asks for one: at these speeds a robot leaves any
fixed camera's view in a second or two, so the choreographer's stage keeps every walk in the vocabulary slow
(≤ 0.4 m/s). A tracker that has to follow real dog motion needs them all the same (the universal tracker's corpus,
``pipeline.tracking.corpus``); the camera's stage is therefore not checked here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import ConfigDict

from pipeline.generation.choreography.shapes import smoothstep
from pipeline.generation.choreography.signals import FL, FPS, FR, RL, RR, TROT_PAIRS, Signals
from pipeline.generation.choreography.solver import (
    REACH_TOLERANCE,
    SPEED_SHARE,
    STAND_S,
    Choreographer,
    Choreography,
    ChoreographyError,
)
from pipeline.motion import Motion
from pipeline.motion.velocity import joint_velocity

PAIRS = {"trot": TROT_PAIRS, "pace": ((FL, RL), (FR, RR))}
RAMP = 0.2  # of the run, speeding up from standing (and as long slowing down to it)


@dataclass(frozen=True)
class RunSettings:
    """The ranges a run is drawn from. Stride periods are a trotting dog's (0.3–0.45 s a cycle at these speeds);
    a speed the legs cannot reach or the motors cannot drive is run slower (``run``)."""

    __pydantic_config__ = ConfigDict(extra="forbid")

    speed_m_s: tuple[float, float] = (0.5, 2.0)
    turn_rad_s: tuple[float, float] = (-1.2, 1.2)
    period_s: tuple[float, float] = (0.3, 0.45)
    step_height_m: tuple[float, float] = (0.04, 0.09)
    seconds: tuple[float, float] = (3.0, 8.0)

    def __post_init__(self) -> None:
        ranges = (self.speed_m_s, self.turn_rad_s, self.period_s, self.step_height_m, self.seconds)
        if any(lo > hi for lo, hi in ranges) or self.speed_m_s[0] <= 0 or self.period_s[0] <= 0 or self.seconds[0] <= 0:
            raise ValueError("each range is (low, high) with low ≤ high; speeds, periods and durations are positive")


def run(choreographer: Choreographer, rng: np.random.Generator, settings: RunSettings, name: str = "") -> Choreography:
    """One run drawn from ``settings``, standing still at both ends. Where a stance foot cannot reach its anchor or
    a joint would pass its share of the motor's speed (the choreographer's own limits), the same run is tried
    slower, by a fifth each time."""
    pattern = str(rng.choice(sorted(PAIRS)))
    speed, turn = rng.uniform(*settings.speed_m_s), rng.uniform(*settings.turn_rad_s)
    period, height = rng.uniform(*settings.period_s), rng.uniform(*settings.step_height_m)
    n = round(rng.uniform(*settings.seconds) * FPS)
    pad = round(STAND_S * FPS)
    allowed = SPEED_SHARE * np.asarray(choreographer.robot.description.motors.velocity_limits)
    for _ in range(8):
        signals = _signals(n, speed, turn, PAIRS[pattern], period, height)
        chor = choreographer.assemble([(pad, signals)], n + 2 * pad + 1, [])
        fastest = float((np.abs(joint_velocity(chor.motion)) / allowed).max())
        if chor.reach_error <= REACH_TOLERANCE and fastest <= 1.0:
            break
        speed, turn = 0.8 * speed, 0.8 * turn
    else:
        raise ChoreographyError(f"no {pattern} the legs can reach or the motors drive, down to {speed:.2f} m/s")
    meta = {"generator": "choreographer", "run": {"pattern": pattern, "speed_m_s": round(float(speed), 3),
            "turn_rad_s": round(float(turn), 3), "period_s": round(float(period), 3)}}  # fmt: skip
    chor.motion = Motion(chor.motion.states, FPS, name=name or f"{pattern}s at {speed:.1f} m/s", meta=meta)
    return chor


def _signals(n: int, speed: float, turn: float, pairs, period: float, height: float) -> Signals:
    """Speed and turn rate ramp up from standing and back down; the path is their integral in the start heading's
    frame; the legs step in ``pairs`` throughout (a foot lands where its hip will be half a stance later)."""
    sig = Signals(n)
    u = np.linspace(0.0, 1.0, n)
    envelope = smoothstep(u / RAMP) * smoothstep((1.0 - u) / RAMP)
    heading = np.cumsum(turn * envelope) / FPS
    sig.travel[:, 0] = np.cumsum(speed * envelope * np.cos(heading)) / FPS
    sig.travel[:, 1] = np.cumsum(speed * envelope * np.sin(heading)) / FPS
    sig.travel[:, 2] = heading
    sig.gait(pairs, period_s=period, height=height, start=0.02, end=0.98)
    return sig
