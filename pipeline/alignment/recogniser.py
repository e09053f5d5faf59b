"""The behaviour recogniser: a small temporal network that reads a trajectory's features and says, for every
frame, which behaviour it shows, on which side and how many repetitions its segment holds.

Convolutions see a fraction of a second; a bidirectional GRU over the whole clip carries what counting and
ordering need. The checkpoint records its architecture, the label sets, the feature normalisation and the
robot it was trained for, as plain tensors and lists (loaded with ``weights_only=True``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from pipeline.alignment.corpus import COUNTS, LABELS, LATERAL
from pipeline.alignment.features import FEATURE_FPS, FEATURES, heading, trajectory_features
from pipeline.motion.motion import Motion
from pipeline.motion.resample import resample


class RecogniserError(ValueError):
    """A checkpoint that is not a recogniser, or one made for other labels or another robot."""


@dataclass(frozen=True)
class RecogniserConfig:
    hidden: int = 64
    layers: int = 2
    kernel: int = 5
    stride: int = 2  # the GRU runs at FEATURE_FPS / stride (the convolutions keep each cycle's phase)


class RecogniserNet(nn.Module):
    def __init__(self, config: RecogniserConfig):
        super().__init__()
        h, k = config.hidden, config.kernel
        self.stride = config.stride
        self.local = nn.Sequential(
            nn.Conv1d(FEATURES, h, k, padding=k // 2),
            nn.GELU(),
            nn.Conv1d(h, h, k, stride=config.stride, padding=k // 2),
            nn.GELU(),
        )
        self.context = nn.GRU(h, h, num_layers=config.layers, batch_first=True, bidirectional=True)
        self.heads = nn.Linear(2 * h, len(LABELS) + len(LATERAL) + len(COUNTS))

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(B, T, FEATURES) normalised features → logits of behaviour, lateral and count, each (B, T, ·)."""
        y = self.local(x.transpose(1, 2)).transpose(1, 2)
        y, _ = self.context(y)
        out = self.heads(y).repeat_interleave(self.stride, dim=1)[:, : x.shape[1]]
        a, b = len(LABELS), len(LABELS) + len(LATERAL)
        return out[..., :a], out[..., a:b], out[..., b:]


@dataclass(frozen=True)
class FrameProbabilities:
    """What the network says of each frame, at FEATURE_FPS."""

    behaviour: np.ndarray  # (T, len(LABELS))
    lateral: np.ndarray  # (T, len(LATERAL))
    count: np.ndarray  # (T, len(COUNTS))
    fps: float = FEATURE_FPS
    heading: np.ndarray | None = None  # (T,) the trajectory's heading (rad, unwrapped), not the network's
    position: np.ndarray | None = None  # (T, 2) the root's place on the floor (m), the trajectory's too


class Recogniser:
    def __init__(self, net: RecogniserNet, config: RecogniserConfig, mean: np.ndarray, std: np.ndarray, robot: str):
        self.net = net.eval()
        self.config = config
        self.mean = np.asarray(mean, dtype=np.float32)
        self.std = np.asarray(std, dtype=np.float32)
        self.robot = robot

    def normalise(self, features: np.ndarray) -> np.ndarray:
        return (features - self.mean) / self.std

    def probabilities(self, motion: Motion) -> FrameProbabilities:
        m = resample(motion, FEATURE_FPS)  # once: trajectory_features' own resampling is then a no-op
        x = torch.from_numpy(self.normalise(trajectory_features(m)))[None]
        with torch.no_grad():
            logits = self.net(x)
        behaviour, lateral, count = (torch.softmax(t[0].float(), dim=-1).numpy() for t in logits)
        return FrameProbabilities(behaviour, lateral, count, heading=heading(m), position=m.root_pos[:, :2])

    def save(self, path: Path, recipe: str) -> Path:
        path.parent.mkdir(parents=True, exist_ok=True)
        torch.save(
            {
                "kind": "behaviour_recogniser",
                "config": asdict(self.config),
                "labels": list(LABELS),
                "lateral": list(LATERAL),
                "counts": list(COUNTS),
                "features": FEATURES,
                "mean": torch.from_numpy(self.mean),
                "std": torch.from_numpy(self.std),
                "robot": self.robot,
                "recipe": recipe,
                "state_dict": {k: v.half() for k, v in self.net.state_dict().items()},  # float16: small in the repo
            },
            path,
        )
        return path

    @staticmethod
    def _checkpoint(path: Path) -> dict:
        try:
            ckpt = torch.load(path, map_location="cpu", weights_only=True)
        except FileNotFoundError:
            raise
        except Exception as exc:
            raise RecogniserError(f"{path} is not a recogniser checkpoint: {type(exc).__name__}") from None
        if not isinstance(ckpt, dict) or ckpt.get("kind") != "behaviour_recogniser":
            raise RecogniserError(f"{path} is not a recogniser checkpoint")
        return ckpt

    @staticmethod
    def recipe_of(path: Path) -> str:
        """The commands that made a checkpoint."""
        return str(Recogniser._checkpoint(path)["recipe"])

    @staticmethod
    def load(path: Path) -> Recogniser:
        ckpt = Recogniser._checkpoint(path)
        if ckpt["labels"] != list(LABELS) or ckpt["lateral"] != list(LATERAL) or ckpt["counts"] != list(COUNTS):
            raise RecogniserError(f"{path} was trained on another vocabulary: retrain it (`unimo alignment train`)")
        if ckpt["features"] != FEATURES:
            raise RecogniserError(f"{path} reads {ckpt['features']} features, these are {FEATURES}: retrain it")
        config = RecogniserConfig(**ckpt["config"])
        net = RecogniserNet(config)
        net.load_state_dict({k: v.float() for k, v in ckpt["state_dict"].items()})
        return Recogniser(net, config, ckpt["mean"].numpy(), ckpt["std"].numpy(), ckpt["robot"])
