"""FID, FVD and per-clip identity consistency between a folder of generated clips and a reference folder.

FID: Fréchet distance between Gaussians fitted to InceptionV3 pool features of frames (every
``frame_stride``-th frame of every clip). FVD: the same over R3D-18 features of ``clip_frames``-frame
windows. Identity consistency: per generated clip, the mean over its frames of the best cosine
similarity to the appearance bank (the quantity the IC loss pushes up). Extractors are any callables
— the built-in networks from local weights, or whatever a caller passes.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from pipeline.generation.video_io import read_video
from pipeline.identity.loss import nearest_bank_similarity

Extractor = Callable[[torch.Tensor], torch.Tensor]


def gaussian(features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    features = np.asarray(features, dtype=np.float64)
    if len(features) < 2:
        raise ValueError(f"a Fréchet distance needs at least 2 feature vectors per set, got {len(features)}")
    return features.mean(0), np.cov(features, rowvar=False)


def frechet_distance(a: np.ndarray, b: np.ndarray) -> float:
    """‖μa − μb‖² + tr(Σa + Σb − 2 (Σa Σb)^½) between Gaussians fitted to two feature sets (N, D)."""
    mu_a, cov_a = gaussian(a)
    mu_b, cov_b = gaussian(b)
    return float(((mu_a - mu_b) ** 2).sum() + np.trace(cov_a) + np.trace(cov_b) - 2 * _trace_sqrt_product(cov_a, cov_b))


def _trace_sqrt_product(cov_a: np.ndarray, cov_b: np.ndarray) -> float:
    """tr((Σa Σb)^½) of two covariances: Σa Σb has the eigenvalues of the symmetric Σa^½ Σb Σa^½, so two symmetric
    eigendecompositions do what a general matrix square root did (scipy's sqrtm: 16 s at 2,048-D on 2 cores), and
    singular covariances need no regularising (their eigenvalues are clipped at 0)."""
    w, v = np.linalg.eigh(cov_a)
    root_a = (v * np.sqrt(np.clip(w, 0.0, None))) @ v.T
    product = root_a @ cov_b @ root_a
    return float(np.sqrt(np.clip(np.linalg.eigvalsh((product + product.T) / 2), 0.0, None)).sum())


def list_clips(folder: str | Path) -> list[Path]:
    clips = sorted(Path(folder).rglob("*.mp4"))
    if not clips:
        raise FileNotFoundError(f"{folder}: no .mp4 clips")
    return clips


def _frames01(frames: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(frames)).permute(0, 3, 1, 2).float() / 255.0


@torch.no_grad()
def frame_features(clips: Iterable[Path], extractor: Extractor, stride: int = 1, batch: int = 32,
                   device: str = "cpu") -> np.ndarray:  # fmt: skip
    out = []
    for clip in clips:
        frames, _ = read_video(clip)
        picked = _frames01(frames[::stride])
        for i in range(0, len(picked), batch):
            out.append(extractor(picked[i : i + batch].to(device)).float().cpu().numpy())
    return np.concatenate(out)


@torch.no_grad()
def clip_features(
    clips: Iterable[Path], extractor: Extractor, clip_frames: int = 16, device: str = "cpu"
) -> np.ndarray:
    """Features of consecutive ``clip_frames`` windows of every clip (a shorter clip holds its last frame)."""
    out = []
    for clip in clips:
        frames, _ = read_video(clip)
        if len(frames) < clip_frames:
            frames = np.concatenate([frames, np.repeat(frames[-1:], clip_frames - len(frames), axis=0)])
        for start in range(0, len(frames) - clip_frames + 1, clip_frames):
            window = _frames01(frames[start : start + clip_frames]).permute(1, 0, 2, 3)[None]
            out.append(extractor(window.to(device)).float().cpu().numpy())
    return np.concatenate(out)


@torch.no_grad()
def identity_scores(clips: Iterable[Path], encoder: Extractor, bank: torch.Tensor, stride: int = 4,
                    device: str = "cpu") -> dict[str, float]:  # fmt: skip
    """Per clip: the mean nearest-bank similarity of its frames."""
    scores = {}
    for clip in clips:
        feats = torch.from_numpy(frame_features([clip], encoder, stride, device=device))
        scores[clip.name] = float(nearest_bank_similarity(feats, bank.to(feats)).mean())
    return scores


@dataclass(frozen=True)
class VideoEvaluation:
    fid: float | None
    fvd: float | None
    identity: dict[str, float]  # clip → mean nearest-bank similarity
    generated: int
    reference: int

    @property
    def mean_identity(self) -> float | None:
        return float(np.mean(list(self.identity.values()))) if self.identity else None


def evaluate_videos(generated: str | Path, reference: str | Path, inception: Extractor | None = None,
                    r3d: Extractor | None = None, identity_encoder: Extractor | None = None,
                    bank: torch.Tensor | None = None, frame_stride: int = 1, clip_frames: int = 16,
                    device: str = "cpu") -> VideoEvaluation:  # fmt: skip
    gen, ref = list_clips(generated), list_clips(reference)
    fid = fvd = None
    if inception is not None:
        fid = frechet_distance(frame_features(gen, inception, frame_stride, device=device),
                               frame_features(ref, inception, frame_stride, device=device))  # fmt: skip
    if r3d is not None:
        fvd = frechet_distance(
            clip_features(gen, r3d, clip_frames, device), clip_features(ref, r3d, clip_frames, device)
        )
    identity = {}
    if identity_encoder is not None and bank is not None:
        identity = identity_scores(gen, identity_encoder, bank, device=device)
    return VideoEvaluation(fid, fvd, identity, len(gen), len(ref))
