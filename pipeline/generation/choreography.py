"""The choreographer: behaviour program → smooth, kinematically valid Motion.

Every behaviour is a parametric primitive over its own phase u ∈ [0, 1] that says, relative to the
neutral stand: how the body moves (height, pitch, roll, yaw, shift), how the base travels (turning,
walking), which feet step (lift-off → landing arcs), and which feet are lifted into a gesture (a
target relative to the body). Envelopes start and end at zero, so segments chain smoothly and every
clip starts and ends at the default standing pose.

Feet are then solved, not animated: stance feet stay on their world anchors (no sliding, on the
floor), stepping feet follow their arcs, gesture feet follow the body; leg IK gives the 12 joints
inside their limits. A segment whose feet cannot be reached is replayed with less amplitude.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch

from pipeline import rotations as rot
from pipeline.motion import Motion
from pipeline.prompts.proposal import BehaviourCall, Proposal
from pipeline.prompts.vocabulary import AMPLITUDES, TEMPOS
from pipeline.robot.ik import solve_feet
from pipeline.robot.kinematics import ForwardKinematics
from pipeline.robot.model import Robot

FPS = 50.0
STAND_S = 0.6  # standing still at both ends
MIN_CLIP_S, MAX_CLIP_S = 5.0, 15.0
REACH_TOLERANCE = 0.004  # m: a stance foot further than this from its anchor is "not reached"
FL, FR, RL, RR = range(4)
LEFT_LEGS, RIGHT_LEGS, FRONT, REAR = (FL, RL), (FR, RR), (FL, FR), (RL, RR)
TROT_PAIRS = ((FL, RR), (FR, RL))


class ChoreographyError(ValueError):
    pass


# --- shapes -----------------------------------------------------------------------------------------
def smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (x * (6 * x - 15) + 10)


def envelope(u: np.ndarray, ramp: float = 0.2) -> np.ndarray:
    """0 → 1 → 0 with zero slope at both ends."""
    return smoothstep(u / ramp) * smoothstep((1 - u) / ramp)


def window(u: np.ndarray, start: float, end: float, ramp: float = 0.1) -> np.ndarray:
    """≈1 inside [start, end], smooth 0 outside."""
    return smoothstep((u - start) / ramp) * smoothstep((end - u) / ramp)


def pulses(u: np.ndarray, count: int, start: float = 0.1, end: float = 0.9, width: float = 0.7) -> np.ndarray:
    """`count` smooth bumps spread over [start, end]; each occupies `width` of its slot."""
    v = (u - start) / (end - start) * count
    slot = np.floor(v)
    frac = v - slot
    bump = np.sin(np.pi * np.clip(frac / width, 0, 1)) ** 2
    return np.where((v >= 0) & (v < count), bump, 0.0)


def osc(u: np.ndarray, cycles: float) -> np.ndarray:
    return np.sin(2 * np.pi * cycles * u)


# --- a segment's signals --------------------------------------------------------------------------------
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


def _side(call: BehaviourCall) -> tuple[int, int, float]:
    """Front and rear leg of the call's side, and +1 for left / -1 for right."""
    return (FL, RL, 1.0) if call.side == "left" else (FR, RR, -1.0)


def _dir(call: BehaviourCall) -> float:
    return 1.0 if call.direction == "left" else -1.0


Primitive = Callable[[Signals, np.ndarray, float, BehaviourCall], None]
PRIMITIVES: dict[str, Primitive] = {}


def primitive(name: str) -> Callable[[Primitive], Primitive]:
    def register(fn: Primitive) -> Primitive:
        PRIMITIVES[name] = fn
        return fn

    return register


# Each primitive fills `s` for phase `u` with amplitude `a` (1 = normal). Angles in rad, lengths in m.
@primitive("sit")
def _sit(s, u, a, c):
    e = envelope(u, 0.3)
    s.pitch[:] = -0.5 * a * e
    s.dz[:] = -0.075 * a * e
    s.shift[:, 0] = -0.08 * a * e


@primitive("lie_down")
def _lie_down(s, u, a, c):
    e = envelope(u, 0.3)
    s.dz[:] = -0.13 * a * e
    s.shift[:, 0] = -0.02 * a * e


@primitive("beg")
def _beg(s, u, a, c):
    e = envelope(u, 0.25)
    s.pitch[:] = -0.45 * a * e
    s.dz[:] = -0.05 * a * e
    s.shift[:, 0] = -0.07 * a * e
    paws = window(u, 0.3, 0.75, 0.12)
    bob = 0.015 * osc(u, 4) * paws
    for leg in FRONT:
        s.raise_leg(leg, paws, np.stack([-0.03 * paws, 0 * u, (0.14 * a) * paws + bob], 1))


@primitive("bow")
def _bow(s, u, a, c):
    e = envelope(u, 0.3)
    s.pitch[:] = 0.32 * a * e
    s.dz[:] = -0.03 * a * e
    s.shift[:, 0] = -0.02 * a * e


@primitive("play_bow")
def _play_bow(s, u, a, c):
    e = envelope(u, 0.25)
    s.pitch[:] = 0.42 * a * e
    s.dz[:] = (-0.04 + 0.012 * osc(u, 3)) * a * e
    s.shift[:, 0] = -0.05 * a * e
    s.yaw[:] = 0.06 * a * osc(u, 1.5) * e


@primitive("stretch")
def _stretch(s, u, a, c):
    e = envelope(u, 0.15)
    wave = np.sin(2 * np.pi * u)
    s.pitch[:] = 0.28 * a * wave * e
    s.shift[:, 0] = -0.06 * a * wave * e
    s.dz[:] = -0.04 * a * np.abs(wave) * e


def _paw_gesture(s, u, a, c, offset: tuple[float, float, float], move: np.ndarray, axis: int) -> None:
    front, _, sign = _side(c)
    w = window(u, 0.12, 0.88, 0.12)
    off = np.zeros((s.n, 3))
    off[:, 0], off[:, 1], off[:, 2] = offset[0] * w, sign * offset[1] * w, offset[2] * a * w
    off[:, axis] += move * w
    s.raise_leg(front, w, off)
    e = envelope(u, 0.15)
    s.shift[:, 1] = -sign * 0.025 * e  # weight away from the raised paw
    s.pitch[:] = -0.1 * a * e
    s.roll[:] = sign * 0.05 * e


@primitive("wave_paw")
def _wave(s, u, a, c):
    _paw_gesture(s, u, a, c, (0.08, 0.02, 0.17), 0.05 * a * osc(u, 1.5 * c.repetitions), axis=1)


@primitive("shake_paw")
def _shake(s, u, a, c):
    _paw_gesture(s, u, a, c, (0.13, 0.0, 0.10), 0.03 * a * osc(u, 2.0 * c.repetitions), axis=2)


@primitive("high_five")
def _high_five(s, u, a, c):
    _paw_gesture(s, u, a, c, (0.16, 0.03, 0.24), 0 * u, axis=2)


@primitive("paw_tap")
def _paw_tap(s, u, a, c):
    front, _, sign = _side(c)
    w = pulses(u, 3 * c.repetitions, width=0.6)
    s.raise_leg(front, w, np.stack([0.03 * w, 0 * u, 0.045 * a * w], 1))
    s.shift[:, 1] = -sign * 0.015 * envelope(u)


@primitive("stomp")
def _stomp(s, u, a, c):
    front, _, sign = _side(c)
    w = pulses(u, c.repetitions, width=0.8)
    s.raise_leg(front, w, np.stack([0.02 * w, 0 * u, 0.11 * a * w], 1))
    s.shift[:, 1] = -sign * 0.03 * envelope(u)
    s.dz[:] = -0.01 * w


@primitive("shake_off")
def _shake_off(s, u, a, c):
    e = envelope(u, 0.15)
    s.roll[:] = 0.22 * a * osc(u, 4 * c.repetitions) * e
    s.dz[:] = -0.02 * e


@primitive("nod")
def _nod(s, u, a, c):
    e = envelope(u, 0.1)
    s.pitch[:] = 0.13 * a * (1 - np.cos(2 * np.pi * 2 * c.repetitions * u)) / 2 * e


@primitive("head_bang")
def _head_bang(s, u, a, c):
    e = envelope(u, 0.1)
    s.pitch[:] = 0.17 * a * (1 - np.cos(2 * np.pi * 4 * c.repetitions * u)) / 2 * e
    s.dz[:] = -0.02 * e


@primitive("look_around")
def _look_around(s, u, a, c):
    e = envelope(u, 0.15)
    s.yaw[:] = 0.42 * a * np.sin(2 * np.pi * u) * e
    s.pitch[:] = -0.05 * e


@primitive("tilt")
def _tilt(s, u, a, c):
    e = envelope(u, 0.3)
    s.roll[:] = -_dir(c) * 0.24 * a * e  # left tilt: left side down
    s.yaw[:] = _dir(c) * 0.08 * e


@primitive("dance")
def _dance(s, u, a, c):
    e = envelope(u, 0.12)
    k = 2 * c.repetitions
    s.dz[:] = 0.025 * a * osc(u, 2 * k) * e
    s.shift[:, 1] = 0.03 * a * osc(u, k / 2) * e
    s.roll[:] = 0.08 * a * osc(u, k / 2) * e
    for leg, phase in ((FL, 0.0), (FR, 0.5)):
        w = np.clip(np.sin(2 * np.pi * (k / 2 * u + phase / 2)), 0, None) ** 2 * window(u, 0.15, 0.85)
        s.raise_leg(leg, w, np.stack([0.03 * w, 0 * u, 0.07 * a * w], 1))


@primitive("sway")
def _sway(s, u, a, c):
    e = envelope(u, 0.15)
    s.shift[:, 1] = 0.05 * a * osc(u, c.repetitions) * e
    s.roll[:] = -0.07 * a * osc(u, c.repetitions) * e


def _jumps(s, u, a, count: int, height: float, crouch: float) -> None:
    slot = u * count
    v = slot - np.floor(slot)
    active = (u > 0) & (u < 1)
    down = -crouch * np.sin(np.pi * np.clip(v / 0.35, 0, 1)) ** 2
    air_phase = np.clip((v - 0.35) / 0.35, 0, 1)
    up = height * a * np.sin(np.pi * air_phase)
    land = -0.5 * crouch * np.sin(np.pi * np.clip((v - 0.7) / 0.3, 0, 1)) ** 2
    s.dz[:] = np.where(active, np.where(v < 0.35, down, np.where(v < 0.7, up, land)), 0.0)
    airborne = np.where(active & (v >= 0.35) & (v < 0.7), np.sin(np.pi * air_phase) ** 0.3, 0.0)
    for leg in range(4):
        s.raise_leg(leg, airborne, np.zeros((s.n, 3)))  # feet travel with the body while airborne


@primitive("hop")
def _hop(s, u, a, c):
    _jumps(s, u, a, 2 * c.repetitions, 0.05, 0.03)


@primitive("jump")
def _jump(s, u, a, c):
    _jumps(s, u, a, c.repetitions, 0.12, 0.07)


def _turn(s, u, a, c, angle: float) -> None:
    s.travel[:, 2] = _dir(c) * angle * smoothstep((u - 0.1) / 0.7)
    s.gait(TROT_PAIRS, period_s=0.5, height=0.06 * min(a, 1.2))


@primitive("spin")
def _spin(s, u, a, c):
    _turn(s, u, a, c, 2 * math.pi)


@primitive("turn_around")
def _turn_around(s, u, a, c):
    _turn(s, u, a, c, math.pi)


def _walk(s, u, a, distance: tuple[float, float]) -> None:
    progress = smoothstep((u - 0.1) / 0.7)
    s.travel[:, 0], s.travel[:, 1] = distance[0] * a * progress, distance[1] * a * progress
    s.gait(TROT_PAIRS, period_s=0.5, height=0.06)


@primitive("walk_forward")
def _walk_forward(s, u, a, c):
    _walk(s, u, a, (0.35 * c.repetitions, 0.0))


@primitive("back_up")
def _back_up(s, u, a, c):
    _walk(s, u, a, (-0.25 * c.repetitions, 0.0))


@primitive("side_step")
def _side_step(s, u, a, c):
    _walk(s, u, a, (0.0, _dir(c) * 0.18 * c.repetitions))


@primitive("march")
def _march(s, u, a, c):
    s.gait(((FL,), (RR,), (FR,), (RL,)), period_s=0.8, height=0.08 * a, duty=0.7)
    s.dz[:] = 0.01 * envelope(u)


@primitive("trot_in_place")
def _trot_in_place(s, u, a, c):
    s.gait(TROT_PAIRS, period_s=0.4, height=0.05 * a)


@primitive("prance")
def _prance(s, u, a, c):
    e = envelope(u, 0.1)
    k = 2 * c.repetitions
    for leg, phase in ((FL, 0.0), (FR, 0.5)):
        w = np.clip(np.sin(2 * np.pi * (k / 2 * u + phase / 2)), 0, None) ** 3 * window(u, 0.1, 0.9)
        s.raise_leg(leg, w, np.stack([0.07 * w, 0 * u, 0.12 * a * w], 1))
    s.dz[:] = 0.02 * np.abs(osc(u, k)) * e
    s.pitch[:] = -0.08 * e


@primitive("pounce")
def _pounce(s, u, a, c):
    crouch = window(u, 0.1, 0.45, 0.12)
    lunge = window(u, 0.5, 0.8, 0.08)
    s.dz[:] = (-0.07 * crouch - 0.03 * lunge) * a
    s.pitch[:] = (-0.12 * crouch + 0.22 * lunge) * a
    s.shift[:, 0] = (-0.05 * crouch + 0.08 * lunge) * a
    for leg in FRONT:
        s.raise_leg(leg, lunge * 0.9, np.stack([0.05 * lunge, 0 * u, 0.05 * lunge], 1))


@primitive("crouch")
def _crouch(s, u, a, c):
    s.dz[:] = -0.10 * a * envelope(u, 0.3)


@primitive("rear_up")
def _rear_up(s, u, a, c):
    e = envelope(u, 0.3)
    s.pitch[:] = -0.55 * a * e
    s.dz[:] = -0.02 * a * e
    s.shift[:, 0] = -0.06 * a * e
    paws = window(u, 0.25, 0.75, 0.1)
    for leg in FRONT:
        s.raise_leg(leg, paws, np.stack([0.02 * paws, 0 * u, 0.06 * paws], 1))


@primitive("scratch")
def _scratch(s, u, a, c):
    _, rear, sign = _side(c)
    w = window(u, 0.15, 0.85, 0.12)
    off = np.stack([0.14 * w, -sign * 0.0 * w, (0.10 * a + 0.025 * osc(u, 6)) * w], 1)
    s.raise_leg(rear, w, off)
    e = envelope(u, 0.15)
    s.shift[:, 1] = -sign * 0.03 * e
    s.roll[:] = sign * 0.08 * e
    s.dz[:] = -0.03 * e


@primitive("kick_back")
def _kick_back(s, u, a, c):
    _, rear, sign = _side(c)
    w = pulses(u, c.repetitions, width=0.75)
    s.raise_leg(rear, w, np.stack([-0.14 * a * w, 0 * u, 0.09 * w], 1))
    s.shift[:, 1] = -sign * 0.025 * envelope(u)
    s.pitch[:] = 0.06 * envelope(u)


@primitive("stretch_leg")
def _stretch_leg(s, u, a, c):
    _, rear, sign = _side(c)
    w = window(u, 0.15, 0.85, 0.15)
    s.raise_leg(rear, w, np.stack([-0.17 * a * w, 0 * u, 0.05 * w], 1))
    e = envelope(u, 0.15)
    s.shift[:, 0] = 0.03 * e
    s.shift[:, 1] = -sign * 0.025 * e
    s.pitch[:] = 0.08 * e


@primitive("wiggle")
def _wiggle(s, u, a, c):
    e = envelope(u, 0.12)
    yaw = 0.16 * a * osc(u, 3 * c.repetitions) * e
    s.yaw[:] = yaw
    s.shift[:, 1] = -0.19 * yaw  # pivot about the head: only the hindquarters swing


@primitive("bounce")
def _bounce(s, u, a, c):
    s.dz[:] = -0.035 * a * (1 - np.cos(2 * np.pi * 2 * c.repetitions * u)) / 2 * envelope(u, 0.1)


@primitive("stand_tall")
def _stand_tall(s, u, a, c):
    e = envelope(u, 0.3)
    s.dz[:] = 0.07 * a * e
    s.pitch[:] = -0.06 * e


@primitive("cower")
def _cower(s, u, a, c):
    e = envelope(u, 0.25)
    s.dz[:] = -0.08 * a * e
    s.pitch[:] = 0.22 * a * e
    s.shift[:, 0] = -0.05 * a * e
    s.roll[:] = 0.03 * osc(u, 8) * e


@primitive("lean")
def _lean(s, u, a, c):
    e = envelope(u, 0.3)
    s.shift[:, 1] = _dir(c) * 0.06 * a * e
    s.roll[:] = -_dir(c) * 0.10 * a * e


@primitive("lean_back")
def _lean_back(s, u, a, c):
    e = envelope(u, 0.3)
    s.shift[:, 0] = -0.07 * a * e
    s.pitch[:] = -0.24 * a * e
    s.dz[:] = -0.03 * a * e


@primitive("push_up")
def _push_up(s, u, a, c):
    f = (1 - np.cos(2 * np.pi * c.repetitions * u)) / 2 * envelope(u, 0.1)
    s.pitch[:] = 0.22 * a * f
    s.dz[:] = -0.04 * a * f
    s.shift[:, 0] = 0.03 * a * f


@primitive("twist")
def _twist(s, u, a, c):
    s.yaw[:] = 0.30 * a * osc(u, c.repetitions) * envelope(u, 0.12)


@primitive("greet")
def _greet(s, u, a, c):
    bow = window(u, 0.05, 0.4, 0.12)
    s.pitch[:] = 0.25 * a * bow
    s.dz[:] = -0.02 * bow
    front, _, sign = _side(c)
    w = window(u, 0.5, 0.92, 0.08)
    off = np.stack([0.08 * w, (sign * 0.02 + 0.05 * osc(u, 3)) * w, 0.16 * a * w], 1)
    s.raise_leg(front, w, off)
    s.shift[:, 1] = -sign * 0.025 * w
    s.pitch[:] += -0.1 * w


@primitive("lower_front")
def _lower_front(s, u, a, c):
    e = envelope(u, 0.3)
    s.pitch[:] = 0.28 * a * e
    s.dz[:] = -0.05 * a * e


# --- the program -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Segment:
    call: BehaviourCall
    start: int  # frame
    frames: int


def plan(calls: tuple[BehaviourCall, ...], tempo: float = 1.0) -> tuple[list[Segment], int]:
    """Lay behaviours out in time: 5–15 s with standing frames at both ends."""
    if not calls:
        raise ChoreographyError("nothing to choreograph: the prompt names no known behaviour")
    seconds = np.array([c.behaviour.seconds * TEMPOS[c.tempo] * c.repetitions * tempo for c in calls])
    body = seconds.sum()
    room = MAX_CLIP_S - 2 * STAND_S - len(calls) / FPS  # per-segment rounding never pushes past 15 s
    if body > room:
        seconds *= room / body
    pad_frames = max(round(STAND_S * FPS), math.ceil((MIN_CLIP_S * FPS - round(seconds.sum() * FPS)) / 2))
    segments, t = [], pad_frames
    for call, s in zip(calls, seconds, strict=True):
        n = round(s * FPS)
        segments.append(Segment(call, t, n))
        t += n
    total = t + pad_frames + 1
    return segments, total


@dataclass
class Choreography:
    motion: Motion
    segments: list[Segment]
    contact: np.ndarray  # (T, 4) True where the foot is planted
    feet: np.ndarray  # (T, 4, 3) solved foot positions
    residual: np.ndarray  # (T, 4) distance of each foot from its target after IK
    reach_error: float  # m, worst planted-foot error


class Choreographer:
    def __init__(self, robot: Robot):
        self.robot = robot
        self.fk = ForwardKinematics(robot, dtype=torch.float64)
        stand = torch.as_tensor(robot.default_state())
        feet = self.fk.feet(stand).numpy()
        self.neutral_body = feet - robot.default_state()[:3]  # default pose: body frame = world frame
        self.contact_z = float(feet[:, 2].mean())
        self.stand_height = float(robot.default_state()[2])

    def __call__(self, proposal: Proposal, name: str = "", seed: int | None = None) -> Choreography:
        """With a seed, amplitudes and durations vary a little (±12 %, ±8 %): candidates of one prompt
        differ the way several takes of a real performance do."""
        rng = np.random.default_rng(seed) if seed is not None else None
        tempo = 1.0 if rng is None else float(rng.uniform(0.92, 1.08))
        segments, total = plan(proposal.behaviours, tempo)
        scales = [
            AMPLITUDES[s.call.amplitude] * (1.0 if rng is None else float(rng.uniform(0.88, 1.12))) for s in segments
        ]
        for _ in range(6):
            result = self._solve(segments, total, scales)
            bad = self._unreached_segment(result, segments)
            if bad is None:
                break
            scales[bad] *= 0.8  # too far for the legs: the same behaviour, smaller
        meta = {
            "generator": "choreographer",
            "prompt": proposal.text,
            "instruction": proposal.instruction,
            "behaviours": [s.call.name for s in segments],
            "amplitude_scales": [round(a, 3) for a in scales],
            "seed": seed,
        }
        result.motion = Motion(result.motion.states, FPS, name=name or proposal.text[:60], meta=meta)
        return result

    # Assemble signals over the clip, place the feet, solve the legs.
    def _solve(self, segments: list[Segment], total: int, scales: list[float]) -> Choreography:
        dz, pitch, roll, yaw = (np.zeros(total) for _ in range(4))
        shift = np.zeros((total, 2))
        lift = np.zeros((total, 4))
        gesture = np.zeros((total, 4, 3))
        base = np.zeros((total, 3))  # x, y, heading
        steps: list[Step] = []
        for seg, amp in zip(segments, scales, strict=True):
            u = np.linspace(0.0, 1.0, seg.frames)
            sig = Signals(seg.frames)
            PRIMITIVES[seg.call.name](sig, u, amp, seg.call)
            sl = slice(seg.start, seg.start + seg.frames)
            dz[sl] += sig.dz
            pitch[sl] += sig.pitch
            roll[sl] += sig.roll
            yaw[sl] += sig.yaw
            shift[sl] += sig.shift
            lift[sl] = np.maximum(lift[sl], sig.lift)
            gesture[sl] += sig.gesture
            origin = base[seg.start - 1] if seg.start > 0 else np.zeros(3)
            c, s_ = math.cos(origin[2]), math.sin(origin[2])
            travel = sig.travel
            base[sl, 0] = origin[0] + c * travel[:, 0] - s_ * travel[:, 1]
            base[sl, 1] = origin[1] + s_ * travel[:, 0] + c * travel[:, 1]
            base[sl, 2] = origin[2] + travel[:, 2]
            base[seg.start + seg.frames :] = base[seg.start + seg.frames - 1]
            steps += [Step(st.leg, st.start + seg.start, st.end + seg.start, st.height, st.lead) for st in sig.steps]

        heading = base[:, 2] + yaw
        cy, sy = np.cos(base[:, 2]), np.sin(base[:, 2])
        root_pos = np.stack(
            [
                base[:, 0] + cy * shift[:, 0] - sy * shift[:, 1],
                base[:, 1] + sy * shift[:, 0] + cy * shift[:, 1],
                self.stand_height + dz,
            ],
            1,
        )
        quat = _ypr_to_quat(heading, pitch, roll)
        anchors, stepping = self._place_feet(base, steps, total)
        body_targets = root_pos[:, None, :] + rot.np_apply(
            rot.rotate, np.repeat(quat[:, None], 4, 1), self.neutral_body[None] + gesture
        )
        w = lift[..., None]
        targets = (1 - w) * anchors + w * body_targets
        targets[..., 2] = np.maximum(targets[..., 2], self.contact_z)
        root = torch.as_tensor(np.concatenate([root_pos, quat], 1))
        initial = torch.as_tensor(np.tile(self.robot.default_state()[7:], (total, 1)))
        ik = solve_feet(self.robot, self.fk, root, torch.as_tensor(targets), initial)
        states = np.concatenate([root_pos, quat, ik.joints.numpy()], 1)
        contact = (lift < 1e-3) & ~stepping
        feet = self.fk.feet(torch.as_tensor(states)).numpy()
        residual = ik.residual.numpy()
        reach = float(residual[contact].max()) if contact.any() else 0.0
        return Choreography(Motion(states, FPS), segments, contact, feet, residual, reach)

    def _place_feet(self, base: np.ndarray, steps: list[Step], total: int) -> tuple[np.ndarray, np.ndarray]:
        """World foot positions from the step schedule: planted between steps, arcs during steps.
        A step lands where the neutral stance will be half a stance later, so the foot stays centred."""

        def neutral(t: int, leg: int) -> np.ndarray:
            x, y, h = base[min(max(t, 0), total - 1)]
            c, s = math.cos(h), math.sin(h)
            nx, ny, _ = self.neutral_body[leg]
            return np.array([x + c * nx - s * ny, y + s * nx + c * ny, self.contact_z])

        anchors = np.zeros((total, 4, 3))
        stepping = np.zeros((total, 4), dtype=bool)
        for leg in range(4):
            planted = neutral(0, leg)
            t = 0
            for st in sorted((s for s in steps if s.leg == leg), key=lambda s: s.start):
                anchors[t : st.start, leg] = planted
                land = neutral(st.end + st.lead, leg)
                phase = smoothstep((np.arange(st.start, st.end) - st.start + 1) / (st.end - st.start))
                arc = planted[None] + phase[:, None] * (land - planted)[None]
                arc[:, 2] += st.height * np.sin(np.pi * phase)
                anchors[st.start : st.end, leg] = arc
                stepping[st.start : st.end, leg] = True
                planted, t = land, st.end
            anchors[t:, leg] = planted
        return anchors, stepping

    def _unreached_segment(self, chor: Choreography, segments: list[Segment]) -> int | None:
        residual = np.where(chor.contact, chor.residual, 0.0)
        worst = residual.max(axis=1)
        if worst.max() <= REACH_TOLERANCE:
            return None
        frame = int(worst.argmax())
        for i, seg in enumerate(segments):
            if seg.start <= frame < seg.start + seg.frames:
                return i
        return None


def _ypr_to_quat(yaw: np.ndarray, pitch: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """q = Rz(yaw) · Ry(pitch) · Rx(roll), w x y z."""

    def axis(v: list[float], angle: np.ndarray) -> np.ndarray:
        return rot.np_apply(rot.from_axis_angle, np.tile(v, (len(angle), 1)), angle)

    qz, qy, qx = axis([0, 0, 1.0], yaw), axis([0, 1.0, 0], pitch), axis([1.0, 0, 0], roll)
    return rot.np_apply(rot.multiply, rot.np_apply(rot.multiply, qz, qy), qx)
