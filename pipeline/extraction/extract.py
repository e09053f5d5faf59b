"""Video → 3D reference trajectory: detect landmarks through the clip, then fit the robot to them."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from pydantic import ConfigDict

from pipeline.devices import check_device
from pipeline.extraction.fitting import ClipLandmarks, FitResult, FitSettings, KinematicFitter
from pipeline.extraction.keypoints import KeypointDetector
from pipeline.generation.video_io import VideoMeta, read_clip
from pipeline.robot.kinematics import ForwardKinematics
from pipeline.robot.model import Robot

# Clips fitted together on a GPU (``ExtractionSettings.pack``): every step of the fit is launch-bound for one
# clip there. On the CPU packing gains nothing (the fit is compute-bound, bench/README.md), so clips go alone.
GPU_PACK = 16


@dataclass(frozen=True)
class ExtractionSettings:
    """The extraction stage's settings for a batch. The keypoint model is named, never given as a path:
    ``default`` is the checkpoint in the repository, other names are registered by the deployment."""

    __pydantic_config__ = ConfigDict(extra="forbid")

    model: str = "default"
    device: str = "auto"
    fit: FitSettings = field(default_factory=FitSettings)
    # Frames through the keypoint model at once (KeypointDetector.track). 1: every crop follows the frame just
    # before, one forward a frame; more: the robot followed on every other frame, then every frame in batches,
    # which a GPU needs. 16 on every device: as accurate as one crop a frame or more on every set measured, the gate
    # benchmark included (bench/README.md, "Batched detection that keeps up").
    detect_batch: int = 16
    # Clips of one actor fitted in one problem (workers.packing): None is GPU_PACK on a GPU and 1 on the CPU.
    # A clip waits up to pack_wait_s for others to fill its pack.
    pack: int | None = None
    pack_wait_s: float = 1.0

    def __post_init__(self) -> None:
        check_device(self.device)
        if self.detect_batch < 1:
            raise ValueError("detect_batch must be at least 1")
        if (self.pack is not None and self.pack < 1) or self.pack_wait_s < 0:
            raise ValueError("pack must be at least 1 and pack_wait_s at least 0")

    def pack_size(self, device: str) -> int:
        if self.pack is not None:
            return self.pack
        return GPU_PACK if device.startswith("cuda") else 1


@dataclass
class Detection:
    """A clip's landmarks as the keypoint model found them."""

    landmarks: ClipLandmarks
    meta: VideoMeta
    seconds: dict[str, float]  # wall time of reading and detecting


@dataclass
class Extraction:
    fit: FitResult
    keypoints: np.ndarray  # (T, K, 2) detected pixels
    meta: VideoMeta
    seconds: dict[str, float] = field(default_factory=dict)  # wall time of each step: read, detect, fit


def detect(
    robot: Robot,
    detector: KeypointDetector,
    video: Path,
    meta: VideoMeta,
    detect_batch: int = ExtractionSettings.detect_batch,
) -> Detection:
    started = time.perf_counter()
    frames = read_clip(video, meta)
    return detect_many(robot, detector, [(frames, meta)], detect_batch, [time.perf_counter() - started])[0]


def detect_many(
    robot: Robot,
    detector: KeypointDetector,
    clips: list[tuple[np.ndarray, VideoMeta]],
    detect_batch: int = ExtractionSettings.detect_batch,
    read_s: list[float] | None = None,
) -> list[Detection]:
    """Clips' landmarks found together (``KeypointDetector.track_many``: a pack of clips takes one clip's sequential
    forwards); each clip's ``detect`` seconds are its share. ``read_s``: the seconds each clip took to read."""
    if detector.landmarks != list(robot.description.landmark_names):
        raise ValueError("the keypoint model was trained for another landmark set")
    started = time.perf_counter()
    fk = ForwardKinematics(robot, dtype=torch.float64)
    standing = fk.landmarks(torch.as_tensor(robot.default_state())).numpy()
    firsts = [meta.camera_model().project_np(standing) for _, meta in clips]
    tracked = detector.track_many([frames for frames, _ in clips], firsts, batch=detect_batch)
    share = (time.perf_counter() - started) / max(len(clips), 1)
    return [
        Detection(ClipLandmarks(keypoints, confidence, meta.fps), meta, {"read": read, "detect": share})
        for (_, meta), (keypoints, confidence), read in zip(clips, tracked, read_s or [0.0] * len(clips), strict=True)
    ]


def fit_detections(
    robot: Robot, detections: list[Detection], settings: FitSettings | None = None, device: str = "cpu"
) -> list[Extraction]:
    """The robot fitted to clips filmed by one camera, all in one problem; each clip's ``fit`` seconds are its
    share of the packed fit's."""
    camera = detections[0].meta.camera
    if any(d.meta.camera != camera for d in detections):
        raise ValueError("clips fitted together must be filmed by one camera")
    started = time.perf_counter()
    fits = KinematicFitter(robot, settings, device).fit_many(
        [d.landmarks for d in detections], detections[0].meta.camera_model()
    )
    share = (time.perf_counter() - started) / len(detections)
    return [
        Extraction(fit, d.landmarks.keypoints, d.meta, {**d.seconds, "fit": share})
        for d, fit in zip(detections, fits, strict=True)
    ]


def extract(
    robot: Robot,
    detector: KeypointDetector,
    video: Path,
    meta: VideoMeta,
    settings: FitSettings | None = None,
    device: str = "cpu",
    detect_batch: int = ExtractionSettings.detect_batch,
) -> Extraction:
    """One clip: detect, then fit."""
    return fit_detections(robot, [detect(robot, detector, video, meta, detect_batch)], settings, device)[0]
