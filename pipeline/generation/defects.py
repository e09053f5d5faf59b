"""What a video model gets wrong, made on purpose: the ``sim`` generator can film a prompt with one defect, so
that every gate is measured against what it exists to reject (``unimo gates bench``) and a batch can emulate a
video model's failure mix (``generation.defects``).

Three families, each defect applied where a video model would make it:

- **prompt**: the clip shows another program than the prompt asked (``pipeline.alignment.prompt_defects``);
- **physics**: the motion filmed is one no Go2 can perform (hovering, a jump too high, joints too fast, feet
  through the floor, skating feet, legs through each other);
- **video**: the film itself is wrong (the robot changes colour or a limb changes length mid-clip, the camera
  shakes or zooms, the robot leaves the frame, frames freeze or drop, the light flickers, an object covers it).

Every defect starts at a random time in the clip's middle and keeps the clip's frame count honest in its
metadata; which one was applied is written to the clip's metadata (``extra.defect``) for the benchmark only:
no gate reads it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import cv2
import mujoco
import numpy as np
from pydantic import ConfigDict

from pipeline.alignment.prompt_defects import PROMPT_DEFECTS, Program
from pipeline.motion import Motion
from pipeline.motion.resample import resample
from pipeline.motion.velocity import joint_velocity
from pipeline.robot.camera import Camera
from pipeline.robot.model import Robot

GRAVITY = 9.81


@dataclass(frozen=True)
class Window:
    """Where in the clip a defect acts: [start, end) in frames of the clip it is applied to."""

    start: int
    end: int

    @staticmethod
    def pick(frames: int, rng: np.random.Generator, share: tuple[float, float] = (0.25, 0.4)) -> Window:
        length = max(2, round(frames * rng.uniform(*share)))
        start = int(rng.integers(max(1, frames // 5), max(2, frames - length - frames // 10)))
        return Window(start, min(frames, start + length))

    def ramp(self, frames: int) -> np.ndarray:
        """(frames,) 0 before the window, rising smoothly to 1 across it, 1 after."""
        x = np.clip((np.arange(frames) - self.start) / max(1, self.end - self.start), 0.0, 1.0)
        return x * x * (3 - 2 * x)

    def bump(self, frames: int) -> np.ndarray:
        """(frames,) 0 outside the window, up to 1 and back down inside it."""
        x = np.clip((np.arange(frames) - self.start) / max(1, self.end - self.start), 0.0, 1.0)
        return np.sin(math.pi * x) ** 2


# --- physics: the motion filmed (50 Hz, before it is resampled to the video's rate) ------------------------


def _lifted(motion: Motion, lift: np.ndarray) -> Motion:
    states = motion.states.copy()
    states[:, 2] += lift
    return motion.with_states(states)


def hovering(robot: Robot, motion: Motion, rng: np.random.Generator) -> Motion:
    """The body rises 10–16 cm and floats there for a second, the legs still doing what they did."""
    n = motion.num_frames
    hold = round(motion.fps * rng.uniform(1.0, 1.4))
    start = int(rng.integers(n // 5, max(n // 5 + 1, n - hold - n // 5)))
    w = Window(start, min(n, start + hold))
    rise = rng.uniform(0.10, 0.16)
    edge = round(0.25 * motion.fps)
    up = Window(max(0, w.start - edge), w.start).ramp(n) - Window(w.end, min(n, w.end + edge)).ramp(n)
    return _lifted(motion, rise * np.clip(up, 0.0, 1.0))


def high_jump(robot: Robot, motion: Motion, rng: np.random.Generator) -> Motion:
    """A ballistic jump 0.6–0.9 m high (gravity obeyed, but beyond what the motors can throw)."""
    height = rng.uniform(0.6, 0.9)
    flight = 2 * math.sqrt(2 * height / GRAVITY)
    t = np.arange(round(flight * motion.fps) + 1) / motion.fps
    start = int(rng.integers(motion.num_frames // 5, max(motion.num_frames // 5 + 1, motion.num_frames // 2)))
    lift = np.zeros(motion.num_frames)
    end = min(motion.num_frames, start + len(t))
    lift[start:end] = np.maximum(0.0, GRAVITY * flight / 2 * t - GRAVITY / 2 * t**2)[: end - start]
    return _lifted(motion, lift)


def too_fast(robot: Robot, motion: Motion, rng: np.random.Generator) -> Motion | None:
    """The motion played 2–16× faster, fast enough that its fastest joint turns 1.1–1.4× faster than its motor
    can (None for a motion whose joints hardly move, such as a nod, or a gait whose cycles a faster replay only
    aliases at 50 Hz: no speed-up makes them too fast)."""
    limits = np.asarray(robot.description.motors.velocity_limits)
    target = rng.uniform(1.1, 1.4)
    for factor in np.geomspace(2.0, 16.0, 16):  # the first speed-up that is fast enough
        # Played `factor` times faster: the same states at `factor` times the rate, resampled to the clip's own.
        states = resample(motion.with_states(motion.states, fps=motion.fps * factor), motion.fps).states
        if (np.abs(joint_velocity(motion.with_states(states))) / limits).max() >= target:
            break
    else:
        return None
    # Standing before and after, so that the clip is still long enough to be a clip.
    pad = np.repeat(states[:1], round(motion.fps), axis=0), np.repeat(states[-1:], round(motion.fps), axis=0)
    return motion.with_states(np.concatenate([pad[0], states, pad[1]]))


def through_floor(robot: Robot, motion: Motion, rng: np.random.Generator) -> Motion:
    """The whole robot sinks 5–9 cm into the floor for a while, feet and all."""
    w = Window.pick(motion.num_frames, rng)
    return _lifted(motion, -rng.uniform(0.05, 0.09) * w.bump(motion.num_frames))


def skating(robot: Robot, motion: Motion, rng: np.random.Generator) -> Motion:
    """The body glides 50–80 cm sideways or forwards at a walk's pace (0.4–0.8 m/s), feet sliding with it."""
    distance, speed = rng.uniform(0.5, 0.8), rng.uniform(0.4, 0.8)
    length = round(1.5 * distance / speed * motion.fps)  # the smooth ramp's mean speed is 2/3 of its peak
    start = int(rng.integers(motion.num_frames // 5, max(motion.num_frames // 5 + 1, motion.num_frames - length)))
    states = motion.states.copy()
    axis = int(rng.integers(2))
    states[:, axis] += rng.choice([-1.0, 1.0]) * distance * Window(start, start + length).ramp(motion.num_frames)
    return motion.with_states(states)


def self_collision(robot: Robot, motion: Motion, rng: np.random.Generator) -> Motion:
    """Both pairs of legs swing inwards through each other for a while (hips 0.9–1.05 rad inwards)."""
    w = Window.pick(motion.num_frames, rng)
    joints = robot.description.joints
    states = motion.states.copy()
    inward = rng.uniform(0.9, 1.05) * w.bump(motion.num_frames)
    for left, right in (("FL", "FR"), ("RL", "RR")):
        states[:, 7 + joints.index(f"{left}_hip_joint")] -= inward  # a left hip's abduction is positive outwards
        states[:, 7 + joints.index(f"{right}_hip_joint")] += inward
    return motion.with_states(states)


# --- video: what is filmed, and how ----------------------------------------------------------------------


@dataclass
class Film:
    """How a clip is filmed: which state each video frame shows, what the renderer's model looks like before
    each frame, and what happens to each image after rendering. The identity film shows each state once."""

    frames: int
    fps: float
    order: np.ndarray | None = None  # (frames_out,) index of the state each video frame shows
    model_edits: list[Callable[[int, mujoco.MjModel], None]] = field(default_factory=list)
    image_edits: list[Callable[[int, np.ndarray], np.ndarray]] = field(default_factory=list)
    states: Callable[[np.ndarray], np.ndarray] | None = None  # a change to the states filmed (leaving the frame)

    @property
    def private_model(self) -> bool:
        return bool(self.model_edits)


def _robot_geoms(robot: Robot, model: mujoco.MjModel) -> np.ndarray:
    return np.flatnonzero(np.isin(model.geom_bodyid, robot.body_ids) & (model.geom_group != 3))


def identity_drift(robot: Robot, film: Film, camera: Camera, rng: np.random.Generator) -> Film:
    """From some frame on, the shell turns another colour (orange, blue, green or red) over half a second."""
    w = Window.pick(film.frames, rng, (0.1, 0.2))
    target = np.array([(0.9, 0.45, 0.1), (0.15, 0.3, 0.85), (0.2, 0.7, 0.25), (0.8, 0.1, 0.1)][rng.integers(4)])
    ramp = w.ramp(film.frames)
    base: dict[str, np.ndarray] = {}

    def edit(i: int, model: mujoco.MjModel) -> None:
        geoms = _robot_geoms(robot, model)
        if not base:
            base["geom"] = model.geom_rgba[geoms, :3].copy()
            base["mat"] = model.mat_rgba[:, :3].copy()
        mats = np.unique(model.geom_matid[geoms][model.geom_matid[geoms] >= 0])
        model.geom_rgba[geoms, :3] = (1 - ramp[i]) * base["geom"] + ramp[i] * target
        model.mat_rgba[mats, :3] = (1 - ramp[i]) * base["mat"][mats] + ramp[i] * target

    film.model_edits.append(edit)
    return film


def limb_resize(robot: Robot, film: Film, camera: Camera, rng: np.random.Generator) -> Film:
    """One leg's shank grows by 40–60 % or shrinks by 30–45 % of the thigh's length over half a second."""
    w = Window.pick(film.frames, rng, (0.1, 0.2))
    leg = str(rng.choice(["FL", "FR", "RL", "RR"]))
    change = rng.uniform(0.4, 0.6) if rng.random() < 0.5 else -rng.uniform(0.3, 0.45)
    ramp = w.ramp(film.frames)
    base: dict[str, np.ndarray] = {}

    def edit(i: int, model: mujoco.MjModel) -> None:
        calf = model.body(f"{leg}_calf").id
        if not base:
            base["pos"] = model.body_pos[calf].copy()
        model.body_pos[calf] = base["pos"] * (1 + change * ramp[i])

    film.model_edits.append(edit)
    return film


def camera_shake(robot: Robot, film: Film, camera: Camera, rng: np.random.Generator) -> Film:
    """The camera shakes (jitter of 4–10 px and up to 1.5°) or zooms in by 15–30 %, for part of the clip."""
    w = Window.pick(film.frames, rng)
    zoom = rng.random() < 0.5
    amount = rng.uniform(0.15, 0.3) if zoom else rng.uniform(4.0, 10.0)
    jitter = rng.normal(size=(film.frames, 3))
    inside = (np.arange(film.frames) >= w.start) & (np.arange(film.frames) < w.end)
    ramp = w.ramp(film.frames)

    def edit(i: int, image: np.ndarray) -> np.ndarray:
        h, wd = image.shape[:2]
        if zoom:
            scale, shift, angle = 1 + amount * ramp[i], (0.0, 0.0), 0.0
        elif inside[i]:
            scale, shift, angle = 1.0, amount * jitter[i, :2], 1.5 * jitter[i, 2] / 3
        else:
            return image
        m = cv2.getRotationMatrix2D((wd / 2, h / 2), angle, scale)
        m[:, 2] += shift
        return cv2.warpAffine(image, m, (wd, h), borderMode=cv2.BORDER_REFLECT)

    film.image_edits.append(edit)
    return film


def leaves_frame(robot: Robot, film: Film, camera: Camera, rng: np.random.Generator) -> Film:
    """The robot wanders out of view: its body drifts along the camera's horizontal until it is gone."""
    w = Window(int(film.frames * rng.uniform(0.4, 0.6)), film.frames)
    right = np.asarray(camera.rotation).reshape(3, 3)[:, 0] * rng.choice([-1.0, 1.0])
    ramp = w.ramp(film.frames)

    def shift(states: np.ndarray) -> np.ndarray:
        out = states.copy()
        out[:, :2] += 1.6 * ramp[:, None] * right[:2] / max(np.linalg.norm(right[:2]), 1e-9)
        return out

    film.states = shift
    return film


def frozen_frames(robot: Robot, film: Film, camera: Camera, rng: np.random.Generator) -> Film:
    """The picture freezes for 0.5–1 s, then jumps to where the motion is (or frames drop: a 0.3–0.6 s jump)."""
    order = np.arange(film.frames)
    start = int(rng.integers(film.frames // 4, max(film.frames // 4 + 1, film.frames // 2)))
    if rng.random() < 0.5:
        hold = max(3, round(rng.uniform(0.5, 1.0) * film.fps))
        order[start : start + hold] = start
    else:
        drop = max(3, round(rng.uniform(0.3, 0.6) * film.fps))
        order = np.concatenate([order[:start], order[start + drop :]])
    film.order = order
    return film


def flicker(robot: Robot, film: Film, camera: Camera, rng: np.random.Generator) -> Film:
    """The exposure flickers by ±15–30 % every few frames for part of the clip."""
    w = Window.pick(film.frames, rng)
    gain = rng.uniform(0.15, 0.3)
    period = int(rng.integers(2, 5))

    def edit(i: int, image: np.ndarray) -> np.ndarray:
        if not w.start <= i < w.end:
            return image
        g = 1 + (gain if (i // period) % 2 else -gain)
        return np.clip(image.astype(np.float32) * g, 0, 255).astype(np.uint8)

    film.image_edits.append(edit)
    return film


def occlusion(robot: Robot, film: Film, camera: Camera, rng: np.random.Generator) -> Film:
    """A flat-coloured object (a box or a ball) crosses in front of the robot for part of the clip."""
    w = Window.pick(film.frames, rng)
    centre = camera.project_np(np.asarray(robot.default_state()[:3]))
    colour = tuple(int(c) for c in rng.integers(30, 220, size=3))
    size = rng.uniform(0.18, 0.3) * camera.height
    ball = rng.random() < 0.5
    direction = rng.choice([-1.0, 1.0])

    def edit(i: int, image: np.ndarray) -> np.ndarray:
        if not w.start <= i < w.end:
            return image
        x = (i - w.start) / max(1, w.end - w.start - 1)  # 0 → 1 across the window
        cx = centre[0] + direction * (x - 0.5) * 0.8 * camera.width * 0.5
        cy = centre[1] + 0.1 * camera.height * math.sin(3 * x)
        out = image.copy()
        if ball:
            cv2.circle(out, (int(cx), int(cy)), int(size / 2), colour, -1, cv2.LINE_AA)
        else:
            half = int(size / 2)
            cv2.rectangle(out, (int(cx) - half, int(cy) - half), (int(cx) + half, int(cy) + half), colour, -1)
        return out

    film.image_edits.append(edit)
    return film


# --- the registry -----------------------------------------------------------------------------------------


class DefectNotApplicable(ValueError):
    """The defect cannot be filmed for this prompt (another side for a call without one)."""


@dataclass(frozen=True)
class Defect:
    name: str
    family: str  # prompt | physics | video
    caught_by: str  # the gate that exists to reject it (the benchmark says whether it does)
    doc: str


PHYSICS_DEFECTS: dict[str, Callable[[Robot, Motion, np.random.Generator], Motion | None]] = {
    "hovering": hovering,
    "high_jump": high_jump,
    "too_fast": too_fast,
    "through_floor": through_floor,
    "skating": skating,
    "self_collision": self_collision,
}
VIDEO_DEFECTS: dict[str, Callable[[Robot, Film, Camera, np.random.Generator], Film]] = {
    "identity_drift": identity_drift,
    "limb_resize": limb_resize,
    "camera_shake": camera_shake,
    "leaves_frame": leaves_frame,
    "frozen_frames": frozen_frames,
    "flicker": flicker,
    "occlusion": occlusion,
}
_CAUGHT_BY = {"identity_drift": "screening", "camera_shake": "screening", "leaves_frame": "screening",
              "flicker": "screening", "occlusion": "screening", "frozen_frames": "screening",
              "limb_resize": "semantic_gate"}  # fmt: skip
DEFECTS: dict[str, Defect] = {
    **{n: Defect(n, "prompt", "alignment_gate", f.__doc__ or "") for n, f in PROMPT_DEFECTS.items()},
    **{n: Defect(n, "physics", "tracking", f.__doc__ or "") for n, f in PHYSICS_DEFECTS.items()},
    **{n: Defect(n, "video", _CAUGHT_BY[n], f.__doc__ or "") for n, f in VIDEO_DEFECTS.items()},
}


@dataclass(frozen=True)
class DefectSettings:
    """A batch's share of clips filmed with each defect (``sim`` only): emulates a video model's failure mix."""

    __pydantic_config__ = ConfigDict(extra="forbid")

    rates: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        unknown = sorted(set(self.rates) - set(DEFECTS))
        if unknown:
            raise ValueError(f"unknown defects {unknown}; known: {sorted(DEFECTS)}")
        if any(not 0.0 <= r <= 1.0 for r in self.rates.values()) or sum(self.rates.values()) > 1.0 + 1e-9:
            raise ValueError("defect rates must each be in [0, 1] and sum to at most 1")

    def pick(self, rng: np.random.Generator) -> str | None:
        """One defect drawn at these rates, or None (a clean clip)."""
        u, total = rng.random(), 0.0
        for name, rate in sorted(self.rates.items()):
            total += rate
            if u < total:
                return name
        return None


def defect_rng(seed: int) -> np.random.Generator:
    """The randomness of the defect a clip of generator seed ``seed`` is filmed with (where and how much)."""
    return np.random.default_rng([seed, 0xDEFEC7])


def defective_program(name: str, program: Program, rng: np.random.Generator) -> Program | None:
    """The program a clip with prompt defect ``name`` shows instead of ``program``; None where it cannot apply."""
    return PROMPT_DEFECTS[name](program, rng)


def defective_motion(name: str, robot: Robot, motion: Motion, rng: np.random.Generator) -> Motion | None:
    """The motion a clip with physics defect ``name`` shows instead; None where it cannot apply."""
    changed = PHYSICS_DEFECTS[name](robot, motion, rng)
    return None if changed is None else replace(changed, name=motion.name)


def infeasible_set(robot: Robot, gesture: Motion, seed: int = 0) -> list[Motion]:
    """Every physics defect on ``gesture`` (a feasible motion whose joints move, such as a wave), each named
    after its defect: references no robot of this kind can perform, which the tracking gate must reject."""
    made = [defective_motion(name, robot, gesture, defect_rng(seed)) for name in PHYSICS_DEFECTS]
    if any(m is None for m in made):
        raise ValueError(f"{gesture.name!r} moves too little to be played too fast for the motors")
    return [replace(m, name=name) for m, name in zip(made, PHYSICS_DEFECTS, strict=True)]


def defective_film(name: str, robot: Robot, frames: int, fps: float, camera: Camera, rng: np.random.Generator) -> Film:
    return VIDEO_DEFECTS[name](robot, Film(frames, fps), camera, rng)
