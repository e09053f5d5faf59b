"""Frozen image encoders for the appearance bank and the IC loss, behind one interface.

``Dinov2Encoder`` wraps transformers' ``Dinov2Model`` (CLS feature) from a local weights directory or
an already-built module (tests use a tiny randomly initialised config). Frames go in as float tensors
in [0, 1], (N, 3, H, W), so that gradients can flow through the encoder into a generator's decode.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

import torch

from pipeline.local_weights import load_local

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class ImageEncoder(Protocol):
    def __call__(self, images: torch.Tensor) -> torch.Tensor:
        """(N, 3, H, W) in [0, 1] → (N, D) unit features (differentiable)."""
        ...


class Dinov2Encoder(torch.nn.Module):
    def __init__(self, weights: str | Path | torch.nn.Module, image_size: int | None = None):
        super().__init__()
        self.model = load_local(weights, "Dinov2Model", "DINOv2")
        self.model.eval().requires_grad_(False)  # frozen: only what feeds it learns
        self.image_size = image_size or int(self.model.config.image_size)
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN)[:, None, None], persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD)[:, None, None], persistent=False)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        x = torch.nn.functional.interpolate(images, size=(self.image_size, self.image_size), mode="bilinear")
        x = (x - self.mean) / self.std
        cls = self.model(pixel_values=x).last_hidden_state[:, 0]
        return torch.nn.functional.normalize(cls, dim=-1)
