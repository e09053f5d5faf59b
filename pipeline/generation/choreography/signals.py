"""What one behaviour asks of the body over its frames (relative to the neutral stand), and the legs' names."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

FPS = 50.0
FL, FR, RL, RR = range(4)
LEFT_LEGS, RIGHT_LEGS, FRONT, REAR = (FL, RL), (FR, RR), (FL, FR), (RL, RR)
TROT_PAIRS = ((FL, RR), (FR, RL))


@dataclass
class Step:
    leg: int
    start: int  # frame (segment-local)
    end: int
    height: float
    lead: int = 0  # frames after touch-down at which the foot should sit under its hip


@dataclass
class Signals:
    """What one behaviour asks for over its n frames (all relative to the neutral stand)."""

    n: int
    dz: np.ndarray = field(init=False)
    pitch: np.ndarray = field(init=False)  # + nose down
    roll: np.ndarray = field(init=False)  # + left side up
    yaw: np.ndarray = field(init=False)  # body yaw offset, not accumulated
    shift: np.ndarray = field(init=False)  # (n, 2) body shift in the heading frame
    travel: np.ndarray = field(init=False)  # (n, 3) base progress (dx, dy in the start heading frame, dyaw)
    lift: np.ndarray = field(init=False)  # (n, 4) gesture weight per leg
    gesture: np.ndarray = field(init=False)  # (n, 4, 3) gesture offset from the neutral foot, body frame
    steps: list[Step] = field(default_factory=list)

    def __post_init__(self) -> None:
        z = np.zeros(self.n)
        self.dz, self.pitch, self.roll, self.yaw = z.copy(), z.copy(), z.copy(), z.copy()
        self.shift = np.zeros((self.n, 2))
        self.travel = np.zeros((self.n, 3))
        self.lift = np.zeros((self.n, 4))
        self.gesture = np.zeros((self.n, 4, 3))

    def raise_leg(self, leg: int, weight: np.ndarray, offset: np.ndarray) -> None:
        self.lift[:, leg] = np.maximum(self.lift[:, leg], weight)
        self.gesture[:, leg] += offset

    def gait(
        self,
        legs_in_phase: tuple[tuple[int, ...], ...],
        period_s: float,
        height: float,
        start: float = 0.06,
        end: float = 0.96,
        duty: float = 0.85,
    ) -> None:
        """Groups of legs take turns stepping over [start, end]: each group once per period, its swing
        filling `duty` of its turn. A foot lands where its hip will be half a stance later."""
        period = max(2 * len(legs_in_phase), round(period_s * FPS))
        turn = period // len(legs_in_phase)
        swing = max(2, int(duty * turn))
        first, last = int(start * self.n), int(end * self.n)
        t, g = first, 0
        while t + swing <= last:
            for leg in legs_in_phase[g % len(legs_in_phase)]:
                self.steps.append(Step(leg, t, t + swing, height, lead=(period - swing) // 2))
            t += turn
            g += 1
