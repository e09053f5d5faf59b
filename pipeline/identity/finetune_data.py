"""The fine-tuning set as training clips: ``metadata.csv`` (video, prompt) + videos, read into tensors.

Every clip starts at its frame 0 — the robot standing in its default pose, which is the image the I2V
model is conditioned on — and is resampled to the model's frame rate and size. A clip shorter than the
window holds its last frame (the robot staying put), so no clip is dropped silently for being short. A clip
longer than the window is left out (``fitting_clips``): cut, it would teach the model that its prompt's
whole motion happens in part of the time.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import cv2
import imageio_ffmpeg
import numpy as np
import torch

from pipeline.generation.video_io import VideoError, read_video


class FinetuneDataError(ValueError):
    """The fine-tuning set is missing, malformed or names videos that are not there."""


@dataclass(frozen=True)
class TrainingClip:
    video: Path
    prompt: str


def read_finetune_set(root: str | Path) -> list[TrainingClip]:
    root = Path(root)
    index = root / "metadata.csv"
    if not index.is_file():
        raise FinetuneDataError(f"{root}: no metadata.csv (make one with `unimo generate-finetune-set`)")
    with index.open(newline="") as fh:
        reader = csv.DictReader(fh)
        if not {"video", "prompt"} <= set(reader.fieldnames or []):
            raise FinetuneDataError(f"{index}: needs the columns video,prompt; has {reader.fieldnames}")
        rows = list(reader)
    clips, missing = [], []
    for line, row in enumerate(rows, start=2):
        path = root / row["video"]
        if not path.is_file():
            missing.append(f"line {line}: {row['video']}")
        elif not row["prompt"].strip():
            raise FinetuneDataError(f"{index} line {line}: empty prompt")
        else:
            clips.append(TrainingClip(path, row["prompt"].strip()))
    if missing:
        raise FinetuneDataError(f"{index}: {len(missing)} videos not found: " + "; ".join(missing[:5]))
    if not clips:
        raise FinetuneDataError(f"{index}: no clips")
    return clips


def clip_seconds(clip: TrainingClip) -> float:
    try:
        _, seconds = imageio_ffmpeg.count_frames_and_secs(str(clip.video))
    except (RuntimeError, OSError) as exc:
        raise FinetuneDataError(f"{clip.video}: unreadable video ({type(exc).__name__})") from exc
    return float(seconds)


def fitting_clips(
    clips: list[TrainingClip], num_frames: int, fps: float
) -> tuple[list[TrainingClip], list[TrainingClip]]:
    """(clips that fit the training window of ``num_frames`` at ``fps``, clips longer than it)."""
    window = num_frames / fps + 0.5 / fps  # half a frame of slack for rounding in the container
    fit, too_long = [], []
    for clip in clips:
        (fit if clip_seconds(clip) <= window else too_long).append(clip)
    return fit, too_long


def frame_indices(source_fps: float, available: int, num_frames: int, fps: float) -> np.ndarray:
    """Indices of ``num_frames`` frames at ``fps`` from frame 0 of a ``source_fps`` video (held at its end)."""
    wanted = np.round(np.arange(num_frames) * source_fps / fps).astype(int)
    return np.minimum(wanted, available - 1)


def to_model_range(frames: np.ndarray, height: int, width: int) -> torch.Tensor:
    """(T, H, W, 3) uint8 → (3, T, height, width) float in [-1, 1], resized with area averaging."""
    if frames.shape[1:3] != (height, width):
        frames = np.stack([cv2.resize(f, (width, height), interpolation=cv2.INTER_AREA) for f in frames])
    x = torch.from_numpy(np.ascontiguousarray(frames)).permute(3, 0, 1, 2).float()
    return x / 127.5 - 1.0


def load_training_clip(clip: TrainingClip, num_frames: int, fps: float, height: int, width: int) -> torch.Tensor:
    try:
        frames, source_fps = read_video(clip.video)
    except VideoError as exc:
        raise FinetuneDataError(str(exc)) from exc
    return to_model_range(frames[frame_indices(source_fps, len(frames), num_frames, fps)], height, width)


class ClipDataset(torch.utils.data.Dataset):
    def __init__(self, clips: list[TrainingClip], num_frames: int, fps: float, height: int, width: int):
        self.clips, self.num_frames, self.fps, self.size = clips, num_frames, fps, (height, width)

    def __len__(self) -> int:
        return len(self.clips)

    def __getitem__(self, i: int) -> dict[str, object]:
        clip = self.clips[i]
        return {"video": load_training_clip(clip, self.num_frames, self.fps, *self.size), "prompt": clip.prompt}
