"""Recogniser training material that went through the real extraction: random behaviour programs,
choreographed, filmed by the ``sim`` generator's renderer and extracted by the extraction stage, each
extracted trajectory keeping its choreography's frame labels.

Noise added to clean choreography (``corpus.augment``) does not copy what extraction does to a motion (root
travel lost, wobble, sliding feet), so the recogniser also learns from real extractions. Each clip is filmed
with one of the ``takes`` (a batch's video scale and fit: the CLI passes the default and the quick preset's),
chosen by the clip's index; clip ``i`` is the same whatever the number of workers, so a run can be resumed.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from pipeline.alignment.corpus import FrameLabels, frame_labels
from pipeline.alignment.features import FEATURE_FPS
from pipeline.extraction.extract import extract
from pipeline.extraction.fitting import FitSettings
from pipeline.extraction.keypoints import KeypointDetector
from pipeline.generation.backend import VIDEO_FPS, film
from pipeline.generation.choreography import ChoreographyError
from pipeline.generation.choreography.solver import Choreographer
from pipeline.generation.video_io import VideoError
from pipeline.motion.motion import Motion
from pipeline.motion.resample import resample
from pipeline.process_pool import map_in_processes
from pipeline.prompts.programs import random_program
from pipeline.prompts.proposal import Proposal
from pipeline.robot.model import Robot, load_robot


@dataclass(frozen=True)
class Take:
    """How a clip is filmed and extracted: the video's scale of the canonical camera and the fit."""

    resolution_scale: float
    fit: FitSettings


@dataclass(frozen=True)
class ExtractedCorpusSettings:
    clips: int = 400
    seed: int = 0
    max_calls: int = 3


@dataclass(frozen=True)
class ExtractedClip:
    index: int
    motion: Motion | None  # None: the clip could not be made (``skipped`` says why)
    labels: FrameLabels | None
    skipped: str = ""


class ClipMaker:
    """Loads the robot, the choreographer and the keypoint model once; ``make`` films and extracts clip ``i``."""

    def __init__(self, robot: Robot, settings: ExtractedCorpusSettings, takes: tuple[Take, ...], keypoints: Path):
        self.robot, self.settings, self.takes = robot, settings, takes
        self.choreographer = Choreographer(robot)
        self.detector = KeypointDetector(keypoints, device="cpu")

    def make(self, index: int) -> ExtractedClip:
        rng = np.random.default_rng([self.settings.seed, index])
        program = random_program(rng, self.settings.max_calls)
        take = self.takes[index % len(self.takes)]
        try:
            chor = self.choreographer(Proposal.of(program), seed=int(rng.integers(2**31)))
            with tempfile.TemporaryDirectory(prefix="unimo-aligncorpus-") as tmp:
                camera = self.robot.canonical_camera.scaled(take.resolution_scale)
                made = film(self.robot, resample(chor.motion, VIDEO_FPS), camera, Path(tmp))
                fitted = extract(self.robot, self.detector, made.video, made.meta, take.fit, "cpu").fit.motion
        except (ChoreographyError, VideoError, ValueError) as exc:
            return ExtractedClip(index, None, None, f"{type(exc).__name__}: {exc}")
        labels = _cut(frame_labels(chor), fitted)
        motion = fitted.with_meta(calls=[asdict(c) for c in program], take=asdict(take))
        return ExtractedClip(index, motion, labels)


def _cut(labels: FrameLabels, motion: Motion) -> FrameLabels:
    """The labels of the frames the extracted motion has (it ends where the video's last frame is)."""
    kept = int(np.floor(motion.duration * FEATURE_FPS + 1e-9)) + 1
    return FrameLabels(*(getattr(labels, f)[:kept] for f in ("behaviour", "lateral", "count")))


def _maker(
    robot: str, settings: ExtractedCorpusSettings, takes: tuple[Take, ...], keypoints: Path
) -> Callable[[int], ExtractedClip]:
    return ClipMaker(load_robot(robot), settings, takes, keypoints).make


def make_extracted_clips(
    indices: list[int],
    settings: ExtractedCorpusSettings,
    takes: tuple[Take, ...],
    keypoints: Path,
    workers: int = 2,
    robot: str = "go2",
    done: Callable[[ExtractedClip], None] | None = None,
) -> list[ExtractedClip]:
    """Clips ``indices`` in ``workers`` processes (one worker is this process), in the order given; ``done``
    hears of each as it is returned."""
    if not takes:
        raise ValueError("at least one take is needed")
    made: list[ExtractedClip] = []
    for clip in map_in_processes(_maker, (robot, settings, takes, keypoints), indices, workers):
        made.append(clip)
        if done is not None:
            done(clip)
    return made
