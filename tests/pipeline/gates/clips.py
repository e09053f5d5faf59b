"""Good clips and deliberately broken ones, for the gate tests."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from pipeline.gates.screening import BuiltinScreener
from pipeline.generation.video_io import VideoMeta, write_mp4


def write_clip(frames: np.ndarray, meta: VideoMeta, out: Path, **meta_changes) -> tuple[Path, Path]:
    out.mkdir(parents=True, exist_ok=True)
    write_mp4(frames, out / "video.mp4", meta.fps)
    meta_path = replace(meta, num_frames=len(frames), **meta_changes).write(out / "video.json")
    return out / "video.mp4", meta_path


def recoloured(frames: np.ndarray, background: np.ndarray, start: int) -> np.ndarray:
    """From ``start`` on, the robot turns red."""
    out = frames.copy()
    for t in range(start, len(frames)):
        mask = BuiltinScreener().silhouette(frames[t], background)
        tinted = frames[t].astype(np.float32) * (1.0, 0.45, 0.45) + (90, 0, 0)
        out[t][mask] = np.clip(tinted, 0, 255).astype(np.uint8)[mask]
    return out


def warped(frames: np.ndarray, background: np.ndarray, start: int, scale: float = 1.6) -> np.ndarray:
    """From ``start`` on, the robot is blown up about its centre (a non-rigid 'new identity')."""
    out = frames.copy()
    for t in range(start, len(frames)):
        mask = BuiltinScreener().silhouette(frames[t], background)
        ys, xs = np.nonzero(mask)
        cx, cy = xs.mean(), ys.mean()
        affine = np.array([[scale, 0, (1 - scale) * cx], [0, scale, (1 - scale) * cy]])
        size = frames.shape[2], frames.shape[1]
        grown = cv2.warpAffine(frames[t], affine, size, flags=cv2.INTER_LINEAR)
        grown_mask = cv2.warpAffine(mask.astype(np.uint8), affine, size, flags=cv2.INTER_NEAREST).astype(bool)
        out[t] = np.where(grown_mask[..., None], grown, background)
    return out


def shaken(frames: np.ndarray, start: int, pixels: float = 4.0, seed: int = 0) -> np.ndarray:
    """From ``start`` on, a hand-held camera: every frame shifted by a few pixels."""
    rng = np.random.default_rng(seed)
    out = frames.copy()
    h, w = frames.shape[1:3]
    for t in range(start, len(frames)):
        dx, dy = rng.uniform(-pixels, pixels, size=2)
        affine = np.array([[1.0, 0, dx], [0, 1.0, dy]])
        out[t] = cv2.warpAffine(frames[t], affine, (w, h), borderMode=cv2.BORDER_REFLECT)
    return out


def walking_out(states: np.ndarray, start: int, metres: float = 1.2) -> np.ndarray:
    """From ``start`` on, the root slides sideways out of the canonical view."""
    out = states.copy()
    ramp = np.clip(np.arange(len(states)) - start, 0, None) / max(1, len(states) - start)
    out[:, 1] += metres * ramp
    return out


def stalled(frames: np.ndarray, start: int, hold: int) -> np.ndarray:
    """The picture of frame ``start`` held for ``hold`` frames, then the clip goes on where the motion is."""
    out = frames.copy()
    out[start : start + hold] = frames[start]
    return out
