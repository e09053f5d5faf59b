"""The recogniser's training material: random behaviour programs, choreographed by our own choreographer, with
per-frame labels (which behaviour, which side, how many repetitions), and augmentations that make a clean
choreography look like an extracted one.

Labels follow the choreographer's segments: the standing frames at both ends are ``stand``; each segment's
frames carry its call. Side and direction share one label (``lateral``), since no behaviour has both.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from pipeline import rotations as rot
from pipeline.alignment.features import FEATURE_FPS
from pipeline.generation.choreography.solver import Choreographer, Choreography
from pipeline.motion.motion import Motion
from pipeline.motion.resample import resample
from pipeline.prompts.programs import random_program
from pipeline.prompts.proposal import Proposal
from pipeline.prompts.vocabulary import SIDES, VOCABULARY
from pipeline.robot.model import Robot

STAND = "stand"
LABELS: tuple[str, ...] = (STAND, *(b.name for b in VOCABULARY))
LATERAL: tuple[str, ...] = ("", *SIDES)
COUNTS: tuple[int, ...] = (1, 2, 3)
IGNORE = -100  # a frame that says nothing about this head (torch's cross-entropy ignore_index)


@dataclass(frozen=True)
class FrameLabels:
    """Per-frame targets at FEATURE_FPS."""

    behaviour: np.ndarray  # (T,) index into LABELS
    lateral: np.ndarray  # (T,) index into LATERAL, IGNORE on stand frames
    count: np.ndarray  # (T,) index into COUNTS, IGNORE where the behaviour does not repeat


def frame_labels(chor: Choreography) -> FrameLabels:
    """Labels of a choreography's frames, sampled at FEATURE_FPS like its features."""
    n = chor.motion.num_frames
    behaviour = np.zeros(n, dtype=np.int64)
    lateral = np.full(n, IGNORE, dtype=np.int64)
    count = np.full(n, IGNORE, dtype=np.int64)
    for seg in chor.segments:
        span = slice(seg.start, seg.start + seg.frames)
        call = seg.call
        behaviour[span] = LABELS.index(call.name)
        lateral[span] = LATERAL.index(call.side or call.direction)
        if call.behaviour.repeatable:
            count[span] = COUNTS.index(call.repetitions)
    pick = _nearest_frames(n, chor.motion.fps, FEATURE_FPS)
    return FrameLabels(behaviour[pick], lateral[pick], count[pick])


def _nearest_frames(frames: int, fps: float, target_fps: float) -> np.ndarray:
    times = np.arange(int(np.floor((frames - 1) / fps * target_fps + 1e-9)) + 1) / target_fps
    return np.clip(np.round(times * fps).astype(int), 0, frames - 1)


@dataclass(frozen=True)
class CorpusSettings:
    clips: int = 3000
    seed: int = 0
    max_calls: int = 3


def make_corpus(
    robot: Robot, settings: CorpusSettings, progress: Callable[[int, int], None] | None = None
) -> list[tuple[Motion, FrameLabels]]:
    """Choreographed clips with their labels; each clip is a random program (in its meta's ``calls``) performed
    with a random take."""
    rng = np.random.default_rng(settings.seed)
    choreographer = Choreographer(robot)
    corpus = []
    for i in range(settings.clips):
        program = random_program(rng, settings.max_calls)
        chor = choreographer(Proposal.of(program), seed=int(rng.integers(2**31)))
        corpus.append((chor.motion.with_meta(calls=[asdict(c) for c in program]), frame_labels(chor)))
        if progress is not None:
            progress(i + 1, settings.clips)
    return corpus


@dataclass(frozen=True)
class Augmentation:
    """What extraction does to a trajectory, as noise: jitter, slow drift, a calibration offset, a different
    playback speed and trimmed standing ends. Magnitudes are drawn per clip up to these."""

    joint_jitter: float = 0.04  # rad, frame to frame
    joint_drift: float = 0.05  # rad, slow
    joint_offset: float = 0.04  # rad, constant per joint
    root_jitter: float = 0.01  # m
    root_drift: float = 0.03  # m
    tilt_jitter: float = 0.03  # rad
    speed: float = 0.1  # playback speed within 1 ± this
    trim_s: float = 0.4  # up to this much of each standing end cut away


def augment(
    motion: Motion, labels: FrameLabels, rng: np.random.Generator, aug: Augmentation
) -> tuple[Motion, FrameLabels]:
    """A noisier, re-timed, trimmed copy of ``motion`` with labels that still match its frames."""
    speed = 1.0 + float(rng.uniform(-aug.speed, aug.speed))
    states = resample(motion, motion.fps / speed).states  # the same frames played at another rate
    labels = _relabel(labels, speed, len(states), motion.fps)
    n = len(states)
    step = motion.fps / FEATURE_FPS  # frames of the clip per label
    moving = np.flatnonzero(labels.behaviour != LABELS.index(STAND))
    keep = round(0.2 * motion.fps)  # some standing stays at each end
    room_head = int(moving[0] * step) - keep if len(moving) else 0
    room_tail = n - 1 - int(moving[-1] * step) - keep if len(moving) else 0
    cut = round(aug.trim_s * motion.fps)
    head = int(rng.integers(0, max(1, min(cut, room_head))))
    tail = int(rng.integers(0, max(1, min(cut, room_tail))))
    states = states[head : n - tail].copy()
    n = len(states)

    def noise(scale: float, dims: int, smooth: bool) -> np.ndarray:
        size = float(rng.uniform(0.0, scale))
        if not smooth:
            return rng.normal(0.0, size, (n, dims))
        knots = rng.normal(0.0, size, (max(2, n // 25 + 2), dims))  # one knot a half-second
        at = np.linspace(0, len(knots) - 1, n)
        return np.stack([np.interp(at, np.arange(len(knots)), knots[:, d]) for d in range(dims)], axis=1)

    states[:, 7:] += noise(aug.joint_jitter, 12, False) + noise(aug.joint_drift, 12, True)
    states[:, 7:] += rng.normal(0.0, float(rng.uniform(0.0, aug.joint_offset)), 12)
    states[:, :3] += noise(aug.root_jitter, 3, False) + noise(aug.root_drift, 3, True)
    tilt = noise(aug.tilt_jitter, 3, True)
    turn = rot.np_apply(rot.exp, tilt)
    states[:, 3:7] = rot.np_apply(lambda a, b: rot.normalize(rot.multiply(a, b)), turn, states[:, 3:7])
    pick = slice(round(head / step), None)
    kept = _nearest_frames(n, motion.fps, FEATURE_FPS).size
    trimmed = FrameLabels(*(getattr(labels, f)[pick][:kept] for f in ("behaviour", "lateral", "count")))
    return Motion(states, motion.fps, motion.name, motion.meta), trimmed


def _relabel(labels: FrameLabels, speed: float, frames: int, fps: float) -> FrameLabels:
    """Labels of a clip replayed ``speed`` times faster: label frame t now shows original frame t·speed."""
    kept = _nearest_frames(frames, fps, FEATURE_FPS).size
    source = np.clip(np.round(np.arange(kept) * speed).astype(int), 0, len(labels.behaviour) - 1)
    return FrameLabels(labels.behaviour[source], labels.lateral[source], labels.count[source])
