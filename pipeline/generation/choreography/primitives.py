"""One parametric primitive per vocabulary behaviour: ``fill(signals, u, amplitude, call)``.

Each fills the signals for phase ``u`` with amplitude ``a`` (1 = normal); angles in rad, lengths in m.
Envelopes start and end at zero, so segments chain smoothly. ``PRIMITIVES`` maps behaviour names to them.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from pipeline.generation.choreography.shapes import envelope, osc, pulses, smoothstep, window
from pipeline.generation.choreography.signals import FL, FPS, FR, FRONT, RL, RR, TROT_PAIRS, Signals
from pipeline.prompts.proposal import BehaviourCall

GRAVITY = 9.81  # m/s²: jumps fly as bodies do
LIE_DOWN_DEPTH = 0.15  # m below standing: the calves near their fold limit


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


@primitive("sit")
def _sit(s, u, a, c):
    e = envelope(u, 0.3)
    s.pitch[:] = -0.5 * a * e
    s.dz[:] = -0.075 * a * e
    s.shift[:, 0] = -0.08 * a * e


@primitive("lie_down")
def _lie_down(s, u, a, c):
    # One depth whatever the amplitude (which only moves the body back): lying down is low on folded legs,
    # and an energetic crouch must stay clearly above it, or no trajectory can tell the two apart.
    e = envelope(u, 0.3)
    s.dz[:] = -LIE_DOWN_DEPTH * e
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


def _hermite(t: np.ndarray, z0: float, v0: float, z1: float, v1: float, duration: float) -> np.ndarray:
    """Cubic from (z0, v0) to (z1, v1) over ``duration`` seconds, ``t`` in [0, 1]."""
    h00, h10 = 2 * t**3 - 3 * t**2 + 1, t**3 - 2 * t**2 + t
    h01, h11 = -2 * t**3 + 3 * t**2, t**3 - t**2
    return h00 * z0 + h10 * duration * v0 + h01 * z1 + h11 * duration * v1


def _jumps(s, u, a, count: int, height: float, crouch: float) -> None:
    """``count`` jumps: crouch, push off, a ballistic flight (the body falls at g, all feet up), land, recover.
    The flight lasts what gravity says for the height, within half of each jump's time."""
    slot_s = s.n / FPS / count
    flight_s = min(math.sqrt(8 * height * a / GRAVITY), 0.5 * slot_s)
    v0 = GRAVITY * flight_s / 2  # take-off speed
    ground = slot_s - flight_s
    phases = [("down", 0.3 * ground), ("push", 0.2 * ground), ("air", flight_s), ("land", 0.2 * ground)]
    phases.append(("recover", slot_s - sum(d for _, d in phases)))
    tau = np.clip(u, 0.0, 1.0 - 1e-9) * count % 1.0 * slot_s  # seconds into the current jump
    dz, air = np.zeros(s.n), np.zeros(s.n)
    start = 0.0
    for name, duration in phases:
        inside = (tau >= start) & (tau < start + duration)
        t = (tau - start) / duration
        if name == "down":
            dz[inside] = -crouch * smoothstep(t[inside])
        elif name == "push":
            dz[inside] = _hermite(t[inside], -crouch, 0.0, 0.0, v0, duration)
        elif name == "air":
            elapsed = t[inside] * duration
            dz[inside] = v0 * elapsed - 0.5 * GRAVITY * elapsed**2
            air[inside] = 1.0
        elif name == "land":
            dz[inside] = _hermite(t[inside], 0.0, -v0, -0.5 * crouch, 0.0, duration)
        else:
            dz[inside] = -0.5 * crouch * (1 - smoothstep(t[inside]))
        start += duration
    s.dz[:] = dz
    for leg in range(4):
        s.raise_leg(leg, air, np.zeros((s.n, 3)))  # feet travel with the body while airborne


@primitive("hop")
def _hop(s, u, a, c):
    _jumps(s, u, a, 2 * c.repetitions, 0.05, 0.03)


@primitive("jump")
def _jump(s, u, a, c):
    _jumps(s, u, a, c.repetitions, 0.12, 0.07)


@primitive("spin")
@primitive("turn_around")
def _turn(s, u, a, c):
    s.travel[:, 2] = _dir(c) * c.behaviour.turn * smoothstep((u - 0.1) / 0.7)
    s.gait(TROT_PAIRS, period_s=0.5, height=0.06 * min(a, 1.2))


@primitive("walk_forward")
@primitive("back_up")
@primitive("side_step")
def _walk(s, u, a, c):
    forward, left = c.behaviour.travel
    sign = _dir(c) if c.behaviour.directed else 1.0
    progress = smoothstep((u - 0.1) / 0.7) * a * c.repetitions
    s.travel[:, 0], s.travel[:, 1] = forward * progress, sign * left * progress
    s.gait(TROT_PAIRS, period_s=0.5, height=0.06)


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
    s.dz[:] = -0.07 * a * envelope(u, 0.3)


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
