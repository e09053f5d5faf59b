"""Heatmap keypoint model (SimpleBaselines-style), its training loop and batched video inference.

A small residual backbone (stride 32, built here, no downloaded weights) and three transposed
convolutions up to stride 4 give one heatmap per landmark. The model reads top-down crops of the
robot; inference follows the robot through a clip by cropping each frame around the previous frame's
landmarks moved on by the robot's image velocity, starting from frame 0 (the canonical standing pose,
whose landmarks the camera predicts). Checkpoints record the landmark names and the crop size with the
weights.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

from pipeline.extraction.synthetic import crop_box, crop_image

STRIDE = 4


@dataclass(frozen=True)
class ModelConfig:
    landmarks: int = 20
    widths: tuple[int, ...] = (32, 64, 128, 256)
    blocks: tuple[int, ...] = (2, 2, 2, 2)
    head: int = 128
    crop: int = 256


class _Block(nn.Module):
    def __init__(self, cin: int, cout: int, stride: int):
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(cin, cout, 3, stride, 1, bias=False),
            nn.BatchNorm2d(cout),
            nn.ReLU(inplace=True),
            nn.Conv2d(cout, cout, 3, 1, 1, bias=False),
            nn.BatchNorm2d(cout),
        )
        self.skip = (
            nn.Identity()
            if stride == 1 and cin == cout
            else nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout))
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.body(x) + self.skip(x))


class HeatmapNet(nn.Module):
    def __init__(self, config: ModelConfig):
        super().__init__()
        self.config = config
        w = config.widths
        layers: list[nn.Module] = [
            nn.Conv2d(3, w[0], 7, 2, 3, bias=False),
            nn.BatchNorm2d(w[0]),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(3, 2, 1),
        ]
        cin = w[0]
        for i, (cout, n) in enumerate(zip(w, config.blocks, strict=True)):
            for b in range(n):
                layers.append(_Block(cin, cout, 2 if (b == 0 and i > 0) else 1))
                cin = cout
        self.backbone = nn.Sequential(*layers)  # stride 32
        up: list[nn.Module] = []
        for _ in range(3):  # → stride 4
            up += [
                nn.ConvTranspose2d(cin, config.head, 4, 2, 1, bias=False),
                nn.BatchNorm2d(config.head),
                nn.ReLU(inplace=True),
            ]
            cin = config.head
        self.head = nn.Sequential(*up, nn.Conv2d(cin, config.landmarks, 1))

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """(B, 3, S, S) in [0, 1] → (B, K, S/4, S/4) heatmaps."""
        mean = images.new_tensor([0.45, 0.45, 0.45]).view(1, 3, 1, 1)
        return self.head(self.backbone((images - mean) / 0.25))


def target_heatmaps(keypoints: torch.Tensor, weight: torch.Tensor, size: int, sigma: float = 2.0) -> torch.Tensor:
    """Gaussian targets (B, K, size, size) for keypoints in heatmap pixels; zero where weight is 0."""
    grid = torch.arange(size, dtype=keypoints.dtype, device=keypoints.device)
    gx = torch.exp(-((grid - keypoints[..., :1]) ** 2) / (2 * sigma**2))
    gy = torch.exp(-((grid - keypoints[..., 1:]) ** 2) / (2 * sigma**2))
    return gy[..., :, None] * gx[..., None, :] * (weight[..., None, None] > 0)


def decode(heatmaps: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
    """Peak of each heatmap refined to sub-pixel by a parabola through the log of its neighbours
    (exact for a Gaussian): (B, K, 2) crop pixels and (B, K) confidences (the peak height)."""
    b, k, _, w = heatmaps.shape
    conf, idx = heatmaps.reshape(b, k, -1).max(dim=-1)
    yi, xi = idx // w, idx % w
    logs = torch.log(torch.nn.functional.pad(heatmaps, (1, 1, 1, 1)).clamp_min(1e-6))
    bi, ki = torch.arange(b)[:, None], torch.arange(k)[None]

    def at(dy: int, dx: int) -> torch.Tensor:
        return logs[bi, ki, yi + 1 + dy, xi + 1 + dx]

    def offset(minus: torch.Tensor, centre: torch.Tensor, plus: torch.Tensor) -> torch.Tensor:
        curvature = (2 * centre - minus - plus).clamp_min(1e-6)
        return (0.5 * (plus - minus) / curvature).clamp(-0.5, 0.5)

    centre = at(0, 0)
    x = xi.float() + offset(at(0, -1), centre, at(0, 1))
    y = yi.float() + offset(at(-1, 0), centre, at(1, 0))
    pixels = (torch.stack([x, y], -1) + 0.5) * STRIDE  # heatmap cell centres → crop pixels
    return pixels.cpu().numpy(), conf.clamp(0, 1).cpu().numpy()


# --- training ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TrainSettings:
    steps: int = 3000
    batch: int = 32
    learning_rate: float = 2e-3
    checkpoint_every: int = 500
    device: str = "cpu"
    seed: int = 0


class KeypointDataset:
    """The on-disk dataset of pipeline/extraction/synthetic.py, loaded into memory."""

    def __init__(self, root: str | Path):
        root = Path(root)
        self.info = json.loads((root / "info.json").read_text())
        ann = np.load(root / "annotations.npz")
        self.keypoints, self.visible = ann["keypoints"], ann["visible"]
        self.images = np.stack(
            [cv2.imread(str(root / "images" / f"{i:06d}.jpg"))[:, :, ::-1] for i in range(self.info["count"])]
        )

    def __len__(self) -> int:
        return len(self.images)


def _augment(images: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """Brightness and colour jitter on uint8 images (B, S, S, 3) → float (B, 3, S, S) in [0, 1]."""
    b = len(images)
    gain = 0.75 + 0.5 * torch.rand(b, 1, 1, 3, generator=generator, device=images.device)
    bias = (torch.rand(b, 1, 1, 1, generator=generator, device=images.device) - 0.5) * 40
    return ((images.float() * gain + bias).clamp(0, 255) / 255.0).permute(0, 3, 1, 2)


def train(
    data: KeypointDataset,
    out_dir: Path,
    settings: TrainSettings = TrainSettings(),
    config: ModelConfig | None = None,
    resume: bool = True,
    progress: Callable[[int, int, float], None] | None = None,
) -> Path:
    """Train (or resume) and write checkpoints; returns the final checkpoint's path: float16 weights with their
    recipe (the data's settings and these) in its ``trained`` record."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    config = config or ModelConfig(landmarks=len(data.info["landmarks"]), crop=data.info["crop"])
    torch.manual_seed(settings.seed)
    rng = np.random.default_rng(settings.seed)
    model = HeatmapNet(config).to(settings.device)
    optimizer = torch.optim.AdamW(model.parameters(), lr=settings.learning_rate, weight_decay=1e-4)
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimizer, settings.learning_rate, total_steps=settings.steps)
    step = 0
    latest = out_dir / "latest.pt"
    if resume and latest.exists():
        state = torch.load(latest, map_location=settings.device, weights_only=True)
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        schedule.load_state_dict(state["schedule"])
        step = state["step"]
    size = config.crop // STRIDE
    dev = settings.device
    weights = np.where(data.visible, 1.0, 0.5).astype(np.float32)
    weights *= ((data.keypoints >= 0) & (data.keypoints < config.crop)).all(-1)
    # The whole set lives on the training device as uint8: augmentation and targets are made there too.
    images_all = torch.as_tensor(data.images, device=dev)
    keypoints_all = torch.as_tensor(data.keypoints / STRIDE - 0.5, device=dev)
    weights_all = torch.as_tensor(weights, device=dev)
    generator = torch.Generator(device=dev).manual_seed(settings.seed + step)
    model.train()
    while step < settings.steps:
        idx = torch.as_tensor(rng.choice(len(data), size=min(settings.batch, len(data)), replace=False), device=dev)
        images = _augment(images_all[idx], generator)
        w = weights_all[idx]
        target = target_heatmaps(keypoints_all[idx], w, size)
        loss = (((model(images) - target) ** 2) * w[..., None, None]).mean() * 1000
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        schedule.step()
        step += 1
        if progress is not None:
            progress(step, settings.steps, loss.item())
        if step % settings.checkpoint_every == 0 or step == settings.steps:
            save_checkpoint(latest, model, data.info["landmarks"], optimizer, schedule, step)
    final = out_dir / "keypoints.pt"
    recipe = {"data": data.info.get("settings", {}), **asdict(settings), "stored": "float16"}
    save_checkpoint(final, model, data.info["landmarks"], step=step, trained=recipe)
    return final


def save_checkpoint(
    path: Path,
    model: HeatmapNet,
    landmarks: list[str],
    optimizer=None,
    schedule=None,
    step: int = 0,
    trained: dict | None = None,
) -> None:
    """A resumable checkpoint (with the optimiser), or with ``trained`` (its recipe) a final one in float16: half
    the bytes in the repository, and the detector is as accurate with it."""
    # On the CPU, so that weights trained on a GPU load where there is none.
    weights = {k: v.cpu() for k, v in model.state_dict().items()}
    if trained is not None:
        weights = {k: v.half() if v.is_floating_point() else v for k, v in weights.items()}
    state = {
        "format": "unimo.keypoint-model/1",
        "config": asdict(model.config),
        "landmarks": list(landmarks),
        "model": weights,
        "step": step,
    }
    if trained is not None:
        state["trained"] = trained
    if optimizer is not None:
        state.update(optimizer=optimizer.state_dict(), schedule=schedule.state_dict())
    tmp = Path(f"{path}.tmp")
    torch.save(state, tmp)
    tmp.replace(path)


# --- inference -----------------------------------------------------------------------------------
class KeypointDetector:
    """The keypoint model at inference. ``bfloat16`` runs its convolutions in bfloat16 (heatmaps decoded in
    float32): off by default on every device, since it is no faster on an H100, where launches and crops bound this
    small model (bench/README.md, "A pack detected together, and the H100 figures")."""

    def __init__(self, checkpoint: str | Path, device: str = "cpu", bfloat16: bool = False):
        state = torch.load(checkpoint, map_location=device, weights_only=True)
        if state.get("format") != "unimo.keypoint-model/1":
            raise ValueError(f"{checkpoint}: not a unimo keypoint model")
        config = state["config"]
        self.config = ModelConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in config.items()})
        self.landmarks: list[str] = state["landmarks"]
        self.device = device
        self.bfloat16 = bfloat16
        model = HeatmapNet(self.config).eval()
        model.load_state_dict(state["model"])
        # Inference only: each batch norm folded into its convolution, and channels-last convolutions on the CPU,
        # together 1.6x faster there, landmarks within 0.001 px (bench/README.md, "A full-width keypoint model");
        # the GPU keeps the layout it was measured with.
        _fold_batch_norms(model)
        self._layout = torch.channels_last if torch.device(device).type == "cpu" else torch.contiguous_format
        self.model = model.to(device, memory_format=self._layout)

    @torch.no_grad()
    def detect_crops(self, crops: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        images = torch.as_tensor(crops, dtype=torch.float32, device=self.device).permute(0, 3, 1, 2) / 255.0
        images = images.contiguous(memory_format=self._layout)
        with torch.autocast(torch.device(self.device).type, dtype=torch.bfloat16, enabled=self.bfloat16):
            heatmaps = self.model(images)
        return decode(heatmaps.float())

    def track(self, frames: np.ndarray, first: np.ndarray, **options: Any) -> tuple[np.ndarray, np.ndarray]:
        """One clip's landmarks: ``track_many`` of that clip alone (the same ``options``)."""
        return self.track_many([frames], [first], **options)[0]

    def track_many(
        self,
        clips: Sequence[np.ndarray],
        firsts: Sequence[np.ndarray],
        padding: float = 1.3,
        min_confidence: float = 0.2,
        batch: int = 1,
        locate_every: int = 2,
        locate_padding: float = 1.6,
        refinements: int = 0,
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Landmarks through each clip: (T, K, 2) frame pixels and (T, K) confidences. ``firsts`` are each clip's
        expected landmark pixels of frame 0 (the canonical standing pose projected by its camera).

        With ``batch`` 1, every frame is cropped around the landmarks found in the frame before it, moved on by the
        robot's image velocity. With more, frames go through the model ``batch`` at a time (one forward for many
        crops, which a GPU needs): the robot is first followed that way on every ``locate_every``-th frame, in
        crops ``locate_padding`` wide (a crop at a time, so that a robot speeding up is never cropped by a guess a
        whole batch old: bench/README.md, "Batched detection that keeps up"); every frame is then cropped where
        those place it (their crops, interpolated), and each of ``refinements`` passes more crops every frame
        around its own landmarks of the pass before (none by default: with the full-width model a second pass is
        no more accurate and costs 1.6x the time, bench/README.md, "A full-width keypoint model").

        Clips go through together, each as it would alone: the frames that clips follow one at a time share
        forwards (a clip each), so a pack takes one clip's sequential forwards, and the batched passes take
        ``batch`` crops of any clips a forward. Every clip's frames are in memory together."""
        if len(clips) != len(firsts):
            raise ValueError("one first pose a clip")
        empty = (np.zeros((0, len(self.landmarks), 2)), np.zeros((0, len(self.landmarks))))
        live = [n for n, frames in enumerate(clips) if len(frames)]
        found: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        if live:
            frames = [clips[n] for n in live]
            first = [np.asarray(firsts[n], dtype=np.float64) for n in live]
            if batch == 1:
                tracked = self._follow(frames, first, padding, min_confidence, [np.arange(len(f)) for f in frames])
            else:
                tracked = self._locate_then_batch(frames, first, padding, min_confidence, batch, locate_every,
                                                  locate_padding, refinements)  # fmt: skip
            found = dict(zip(live, tracked, strict=True))
        return [found.get(n, empty) for n in range(len(clips))]

    def _locate_then_batch(
        self,
        clips: list[np.ndarray],
        firsts: list[np.ndarray],
        padding: float,
        min_confidence: float,
        batch: int,
        locate_every: int,
        locate_padding: float,
        refinements: int,
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        located = [np.unique(np.r_[np.arange(0, len(f), locate_every), len(f) - 1]) for f in clips]
        boxes = []
        for times, (k, c), frames in zip(
            located, self._follow(clips, firsts, locate_padding, min_confidence, located), clips, strict=True
        ):
            # Each frame's crop between two located frames: their boxes, interpolated.
            placed = np.stack([crop_box(p, padding) for p in _confident(k, c, min_confidence)])
            t = np.arange(len(frames))
            boxes.append(np.stack([np.interp(t, times, placed[:, i]) for i in range(4)], axis=1))
        found = self._detect_all(clips, boxes, batch)
        for _ in range(refinements):
            boxes = [np.stack([crop_box(p, padding) for p in _confident(k, c, min_confidence)]) for k, c in found]
            found = self._detect_all(clips, boxes, batch)
        return found

    def _detect_all(
        self, clips: list[np.ndarray], boxes: list[np.ndarray], batch: int
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Every frame's landmarks in its crop (``boxes``: a clip's, a frame each), ``batch`` crops a forward."""
        frames = [(n, t) for n, f in enumerate(clips) for t in range(len(f))]
        every_box = np.concatenate(boxes)
        found = [
            self._detect_boxes(
                [clips[n][t] for n, t in frames[start : start + batch]], every_box[start : start + batch]
            )
            for start in range(0, len(frames), batch)
        ]
        keypoints, confidence = np.concatenate([k for k, _ in found]), np.concatenate([c for _, c in found])
        ends = np.cumsum([len(f) for f in clips])
        return list(zip(np.split(keypoints, ends[:-1]), np.split(confidence, ends[:-1]), strict=True))

    def _detect_boxes(self, images: list[np.ndarray], boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The landmarks of ``images`` in their crops ``boxes`` (one forward), in frame pixels."""
        crops = np.stack([crop_image(image, box, self.config.crop) for image, box in zip(images, boxes, strict=True)])
        pixels, confidence = self.detect_crops(crops)
        return pixels * boxes[:, None, 2:3] / self.config.crop + boxes[:, None, :2], confidence

    def _follow(
        self,
        clips: list[np.ndarray],
        firsts: list[np.ndarray],
        padding: float,
        min_confidence: float,
        times: list[np.ndarray],
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Each clip's frames ``times`` one at a time, each cropped where its ``_Follower`` expects the robot; the
        clips' i-th frames go through one forward together."""
        followers = [_Follower(first) for first in firsts]
        found = [(np.zeros((len(t), len(self.landmarks), 2)), np.zeros((len(t), len(self.landmarks)))) for t in times]
        for i in range(max(len(t) for t in times)):
            live = [n for n, t in enumerate(times) if i < len(t)]
            boxes = np.stack([followers[n].box(times[n][i], padding) for n in live])
            k, c = self._detect_boxes([clips[n][times[n][i]] for n in live], boxes)
            for j, n in enumerate(live):
                found[n][0][i], found[n][1][i] = k[j], c[j]
                followers[n].saw(times[n][i], k[j], c[j], min_confidence)
        return found


@torch.no_grad()
def _fold_batch_norms(model: nn.Module) -> None:
    """Each (transposed) convolution followed by a batch norm becomes one convolution, in place (eval mode)."""
    for layers in [m for m in model.modules() if isinstance(m, nn.Sequential)]:
        for i in range(len(layers) - 1):
            conv, norm = layers[i], layers[i + 1]
            if isinstance(conv, (nn.Conv2d, nn.ConvTranspose2d)) and isinstance(norm, nn.BatchNorm2d):
                layers[i] = fuse_conv_bn_eval(conv, norm, transpose=isinstance(conv, nn.ConvTranspose2d))
                layers[i + 1] = nn.Identity()


class _Follower:
    """Where one clip's robot is expected, as it is followed frame by frame: around the landmarks of the last frame
    found, moved on by the robot's image velocity since then. A running robot moves further between frames than the
    training crops' centring error, and a crop that lags it loses it (bench/README.md, "A running robot")."""

    def __init__(self, first: np.ndarray):
        self.found_at, self.found, self.good = -1, first, np.ones(len(first), dtype=bool)
        self.velocity = np.zeros(2)  # pixels a frame

    def box(self, t: int, padding: float) -> np.ndarray:
        return crop_box(self.found[self.good] + self.velocity * (t - self.found_at), padding)

    def saw(self, t: int, keypoints: np.ndarray, confidence: np.ndarray, min_confidence: float) -> None:
        now = confidence >= min_confidence
        if now.sum() < 4:
            return
        if self.found_at >= 0 and (both := now & self.good).sum() >= 4:
            # The median landmark's motion is the body's, not a swinging limb's; averaged with the velocity
            # before, since a bouncing gait reverses its image motion every few frames (a pronk's crops
            # overshot it: bench/README.md, "A running robot").
            moved = np.median(keypoints[both] - self.found[both], axis=0) / (t - self.found_at)
            self.velocity = 0.5 * self.velocity + 0.5 * moved
        self.found_at, self.found, self.good = t, keypoints, now


def _confident(keypoints: np.ndarray, confidence: np.ndarray, min_confidence: float) -> list[np.ndarray]:
    """Each frame's confident landmarks (at least 4), else those of the nearest frame that has them."""
    good = confidence >= min_confidence
    usable = np.flatnonzero(good.sum(1) >= 4)
    if not len(usable):
        return list(keypoints)
    after = np.clip(np.searchsorted(usable, np.arange(len(keypoints))), 0, len(usable) - 1)
    before = np.clip(after - 1, 0, len(usable) - 1)
    t = np.arange(len(keypoints))
    nearest = np.where(np.abs(usable[before] - t) < np.abs(usable[after] - t), usable[before], usable[after])
    return [keypoints[u][good[u]] for u in nearest]
