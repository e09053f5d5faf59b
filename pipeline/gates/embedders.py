"""Image embedders for the semantic gate, behind one interface.

- ``SilhouetteEmbedder`` (built-in, offline): the robot's silhouette against the fixed camera's
  background plate, described by gradient-orientation histograms (HOG) and a coarse occupancy map.
  It sees pose and placement, not texture, so a MuJoCo re-render and a generated video of the same
  motion look alike to it.
- ``ClipEmbedder``: a CLIP image encoder (transformers) from a local weights directory.

Each carries the threshold calibrated for it (``bench/semantic_calibration.py``); the batch's gate
settings may override it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

import cv2
import numpy as np
import torch

from pipeline.local_weights import load_local


class ImageEmbedder(Protocol):
    name: str
    default_threshold: float  # mean cosine similarity a correct re-render reaches

    def embed(self, frames: np.ndarray, background: np.ndarray | None = None) -> np.ndarray:
        """(N, H, W, 3) uint8 RGB → (N, D) unit vectors. ``background``: the plate, for embedders that use it."""
        ...


def _unit(x: np.ndarray) -> np.ndarray:
    return x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-12)


class SilhouetteEmbedder:
    name = "silhouette"
    default_threshold = (
        0.92  # calibrated (bench/semantic_calibration.py): AUC 1.0 on 16 clips, 0.918 between the classes
    )

    def __init__(self, scale: float = 0.25, level: float = 28.0):
        self.scale, self.level = scale, level

    def _soft_mask(self, frame: np.ndarray, background: np.ndarray) -> np.ndarray:
        diff = np.abs(frame.astype(np.float32) - background.astype(np.float32)).max(axis=-1)
        soft = np.clip((diff - self.level) / self.level, 0.0, 1.0)
        h, w = soft.shape
        small = cv2.resize(
            soft, (int(w * self.scale) // 8 * 8, int(h * self.scale) // 8 * 8), interpolation=cv2.INTER_AREA
        )
        return cv2.GaussianBlur(small, (0, 0), 1.0)

    def embed(self, frames: np.ndarray, background: np.ndarray | None = None) -> np.ndarray:
        if background is None:
            raise ValueError("the silhouette embedder needs the camera's background plate")
        out = []
        for frame in frames:
            mask = self._soft_mask(frame, background)
            occupancy = cv2.resize(mask, (mask.shape[1] // 4, mask.shape[0] // 4), interpolation=cv2.INTER_AREA)
            out.append(np.concatenate([_unit(_orientation_histograms(mask).ravel()), _unit(occupancy.ravel())]))
        return _unit(np.stack(out))


def _orientation_histograms(image: np.ndarray, cell: int = 8, bins: int = 9) -> np.ndarray:
    """HOG-style cells: gradient magnitude summed per unsigned orientation bin, (H/cell, W/cell, bins)."""
    gx = cv2.Sobel(image, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(image, cv2.CV_32F, 0, 1, ksize=3)
    magnitude = np.hypot(gx, gy)
    index = (np.mod(np.arctan2(gy, gx), np.pi) / np.pi * bins).astype(int) % bins
    h, w = image.shape[0] // cell, image.shape[1] // cell
    onehot = (index[..., None] == np.arange(bins)) * magnitude[..., None]
    return onehot[: h * cell, : w * cell].reshape(h, cell, w, cell, bins).sum(axis=(1, 3))


class ClipEmbedder:
    """CLIP's image tower and projection (``CLIPVisionModelWithProjection``) from local weights."""

    name = "clip"
    default_threshold = 0.85  # the paper's threshold for CLIP

    MEAN = (0.48145466, 0.4578275, 0.40821073)
    STD = (0.26862954, 0.26130258, 0.27577711)

    def __init__(self, weights: str | Path | torch.nn.Module, device: str = "cpu", batch_size: int = 32):
        self.model = load_local(weights, "CLIPVisionModelWithProjection", "CLIP").to(device).eval()
        self.device, self.batch_size = device, batch_size
        self.size = int(self.model.config.image_size)

    def _preprocess(self, frames: np.ndarray) -> torch.Tensor:
        x = torch.as_tensor(frames, device=self.device).permute(0, 3, 1, 2).float() / 255.0
        h, w = x.shape[-2:]
        scale = self.size / min(h, w)  # shorter side to the model's size, then the centre square
        x = torch.nn.functional.interpolate(
            x, size=(round(h * scale), round(w * scale)), mode="bicubic", antialias=True
        )
        top, left = (x.shape[-2] - self.size) // 2, (x.shape[-1] - self.size) // 2
        x = x[..., top : top + self.size, left : left + self.size]
        mean = torch.tensor(self.MEAN, device=self.device)[:, None, None]
        std = torch.tensor(self.STD, device=self.device)[:, None, None]
        return (x.clamp(0, 1) - mean) / std

    @torch.no_grad()
    def embed(self, frames: np.ndarray, background: np.ndarray | None = None) -> np.ndarray:
        out = []
        for i in range(0, len(frames), self.batch_size):
            pixels = self._preprocess(frames[i : i + self.batch_size])
            out.append(self.model(pixel_values=pixels).image_embeds.float().cpu().numpy())
        return _unit(np.concatenate(out))


def calibrated_threshold(builtin: bool) -> float:
    """The calibrated similarity threshold of the built-in embedder, or of CLIP."""
    return SilhouetteEmbedder.default_threshold if builtin else ClipEmbedder.default_threshold
