"""Video → 3D reference trajectory: detect landmarks through the clip, then fit the robot to them."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from pydantic import ConfigDict

from pipeline.devices import check_device
from pipeline.extraction.fitting import FitResult, FitSettings, KinematicFitter
from pipeline.extraction.keypoints import KeypointDetector
from pipeline.generation.video_io import VideoMeta, read_clip
from pipeline.robot.kinematics import ForwardKinematics
from pipeline.robot.model import Robot


@dataclass(frozen=True)
class ExtractionSettings:
    """The extraction stage's settings for a batch. The keypoint model is named, never given as a path:
    ``default`` is the checkpoint in the repository, other names are registered by the deployment."""

    __pydantic_config__ = ConfigDict(extra="forbid")

    model: str = "default"
    device: str = "auto"
    fit: FitSettings = field(default_factory=FitSettings)
    # Frames through the keypoint model at once (KeypointDetector.track). 1: every crop follows the frame just
    # before, one forward a frame; more: three batched passes, which a GPU needs. 1 by default: batches of 16 lost
    # the robot on a gate-benchmark clip that one crop a frame follows (bench/README.md, "Batched detection").
    detect_batch: int = 1

    def __post_init__(self) -> None:
        check_device(self.device)
        if self.detect_batch < 1:
            raise ValueError("detect_batch must be at least 1")


@dataclass
class Extraction:
    fit: FitResult
    keypoints: np.ndarray  # (T, K, 2) detected pixels
    meta: VideoMeta
    seconds: dict[str, float] = field(default_factory=dict)  # wall time of each step: read, detect, fit


def extract(
    robot: Robot,
    detector: KeypointDetector,
    video: Path,
    meta: VideoMeta,
    settings: FitSettings | None = None,
    device: str = "cpu",
    detect_batch: int = ExtractionSettings.detect_batch,
) -> Extraction:
    started = time.perf_counter()
    frames = read_clip(video, meta)
    read_at = time.perf_counter()
    fps = meta.fps
    if detector.landmarks != list(robot.description.landmark_names):
        raise ValueError("the keypoint model was trained for another landmark set")
    camera = meta.camera_model()
    fk = ForwardKinematics(robot, dtype=torch.float64)
    first = camera.project_np(fk.landmarks(torch.as_tensor(robot.default_state())).numpy())  # frame 0: standing
    keypoints, confidence = detector.track(frames, first, batch=detect_batch)
    detected_at = time.perf_counter()
    fit = KinematicFitter(robot, settings, device).fit(keypoints, confidence, camera, fps)
    seconds = {"read": read_at - started, "detect": detected_at - read_at, "fit": time.perf_counter() - detected_at}
    return Extraction(fit, np.asarray(keypoints), meta, seconds)
