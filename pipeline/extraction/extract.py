"""Video → 3D reference trajectory: detect landmarks through the clip, then fit the robot to them."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch

from pipeline.extraction.fitting import FitResult, FitSettings, KinematicFitter
from pipeline.extraction.keypoints import KeypointDetector
from pipeline.generation.video_io import VideoMeta, read_clip
from pipeline.robot.kinematics import ForwardKinematics
from pipeline.robot.model import Robot


@dataclass
class Extraction:
    fit: FitResult
    keypoints: object  # (T, K, 2) detected pixels
    meta: VideoMeta


def extract(
    robot: Robot, detector: KeypointDetector, video: Path, meta: VideoMeta, settings: FitSettings | None = None
) -> Extraction:
    frames = read_clip(video, meta)
    fps = meta.fps
    if detector.landmarks != list(robot.description.landmark_names):
        raise ValueError("the keypoint model was trained for another landmark set")
    camera = meta.camera_model()
    fk = ForwardKinematics(robot, dtype=torch.float64)
    first = camera.project_np(fk.landmarks(torch.as_tensor(robot.default_state())).numpy())  # frame 0: standing
    keypoints, confidence = detector.track(frames, first)
    fit = KinematicFitter(robot, settings).fit(keypoints, confidence, camera, fps)
    return Extraction(fit, keypoints, meta)
