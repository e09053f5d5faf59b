"""Training the behaviour recogniser on corpora (``pipeline.alignment.corpus_file``), resumable.

Every step draws clips, as many from each corpus (choreographed, extracted), augments them freshly
(``augment``), and fits all three heads per frame. The last ``holdout`` share of each corpus is never trained
on: it measures frame accuracy and whole-program accuracy (decoded program equal to the clip's own, side and
count included) at every checkpoint, per corpus. Training can start from another recogniser's weights
(``init``: fine-tuning the built-in one on new material).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from pipeline.alignment.corpus import IGNORE, Augmentation, FrameLabels, augment
from pipeline.alignment.decode import decode
from pipeline.alignment.features import trajectory_features
from pipeline.alignment.gate import expected_program
from pipeline.alignment.recogniser import FrameProbabilities, Recogniser, RecogniserConfig, RecogniserNet
from pipeline.motion.motion import Motion
from pipeline.prompts.proposal import BehaviourCall, Proposal

LATEST = "latest.pt"
FINAL = "recogniser.pt"


@dataclass(frozen=True)
class TrainSettings:
    steps: int = 3000
    batch: int = 24
    lr: float = 2e-3
    seed: int = 0
    holdout: float = 0.1
    save_every: int = 250
    config: RecogniserConfig = field(default_factory=RecogniserConfig)
    augmentation: Augmentation = field(default_factory=Augmentation)


@dataclass(frozen=True)
class Corpus:
    name: str
    clips: list[tuple[Motion, FrameLabels]]
    programs: list[tuple[BehaviourCall, ...]]


@dataclass(frozen=True)
class Evaluation:
    clips: int
    frame_accuracy: float  # behaviour head, every frame
    program_accuracy: float  # decoded program equals the clip's own


def _batch(
    clips: list[tuple[Motion, FrameLabels]], rec: Recogniser, rng: np.random.Generator, aug: Augmentation | None
) -> tuple[torch.Tensor, tuple[torch.Tensor, ...]]:
    """Features padded by repeating the last (standing) frame; padded frames carry no labels."""
    made = [augment(m, lab, rng, aug) if aug is not None else (m, lab) for m, lab in clips]
    feats = [rec.normalise(trajectory_features(m)) for m, _ in made]
    length = max(len(f) for f in feats)
    x = np.stack([np.concatenate([f, np.repeat(f[-1:], length - len(f), axis=0)]) for f in feats])
    targets = []
    for name in ("behaviour", "lateral", "count"):
        t = np.full((len(made), length), IGNORE, dtype=np.int64)
        for i, (_, lab) in enumerate(made):
            t[i, : len(getattr(lab, name))] = getattr(lab, name)
        targets.append(torch.from_numpy(t))
    return torch.from_numpy(x), tuple(targets)


def _normalisation(clips: list[tuple[Motion, FrameLabels]]) -> tuple[np.ndarray, np.ndarray]:
    feats = np.concatenate([trajectory_features(m) for m, _ in clips[:400]])
    return feats.mean(axis=0), feats.std(axis=0) + 1e-3


def evaluate(
    rec: Recogniser, clips: list[tuple[Motion, FrameLabels]], programs: list[tuple[BehaviourCall, ...]]
) -> Evaluation:
    hits = frames = exact = 0
    for (motion, labels), program in zip(clips, programs, strict=True):
        p: FrameProbabilities = rec.probabilities(motion)
        hits += int((p.behaviour.argmax(axis=1) == labels.behaviour).sum())
        frames += len(labels.behaviour)
        seen = decode(p).program()
        asked = expected_program(Proposal.of(program))
        exact += [(c.name, c.side, c.direction, c.repetitions) for c in seen] == [
            (c.name, c.side, c.direction, c.repetitions) for c in asked
        ]
    return Evaluation(len(clips), hits / max(frames, 1), exact / max(len(clips), 1))


def train(
    corpora: Sequence[Corpus],
    out: Path,
    settings: TrainSettings,
    robot: str,
    recipe: str,
    progress: Callable[[int, int, float, dict[str, Evaluation] | None], None] | None = None,
    init: Path | None = None,
) -> tuple[Path, dict[str, Evaluation]]:
    """Train (or resume from ``out/latest.pt``) and write ``out/recogniser.pt``; returns it and its holdout
    evaluation per corpus."""
    if not corpora or any(len(c.clips) < 2 for c in corpora):
        raise ValueError("every corpus needs at least two clips (one to train on, one held out)")
    torch.manual_seed(settings.seed)
    trained, held = [], {}
    for c in corpora:
        split = len(c.clips) - max(1, round(settings.holdout * len(c.clips)))
        trained.append(c.clips[:split])
        held[c.name] = (c.clips[split:], c.programs[split:])
    identity = str({**asdict(settings), "corpora": [(c.name, len(c.clips)) for c in corpora], "init": str(init)})
    net = RecogniserNet(settings.config)
    optim = torch.optim.AdamW(net.parameters(), lr=settings.lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(optim, settings.lr, total_steps=settings.steps, pct_start=0.05)
    start, rng_state = 0, None
    latest = out / LATEST
    if latest.exists():
        ckpt = torch.load(latest, map_location="cpu", weights_only=True)
        if ckpt["settings"] != identity:
            raise ValueError(
                f"{latest} belongs to a run with other settings or data: resume with those, or train into another "
                "folder"
            )
        net.load_state_dict(ckpt["net"])
        optim.load_state_dict(ckpt["optim"])
        sched.load_state_dict(ckpt["sched"])
        mean, std, start, rng_state = ckpt["mean"].numpy(), ckpt["std"].numpy(), int(ckpt["step"]), ckpt["rng"]
    elif init is not None:
        base = Recogniser.load(init)
        if base.config != settings.config:
            raise ValueError(f"{init} has another network ({base.config}) than these settings ({settings.config})")
        net.load_state_dict(base.net.state_dict())
        mean, std = base.mean, base.std  # the features it learnt to read
    else:
        mean, std = _normalisation([clip for part in trained for clip in part])
    rec = Recogniser(net, settings.config, mean, std, robot)
    rng = np.random.default_rng(settings.seed)
    if rng_state is not None:
        rng.bit_generator.state = _rng_state(rng_state)
    loss_fn = nn.CrossEntropyLoss(ignore_index=IGNORE)
    evaluation = None
    out.mkdir(parents=True, exist_ok=True)
    shares = [len(range(i, settings.batch, len(trained))) for i in range(len(trained))]  # as many from each
    for step in range(start, settings.steps):
        net.train()
        batch = [
            part[i]
            for part, k in zip(trained, shares, strict=True)
            for i in rng.choice(len(part), k, replace=k > len(part))
        ]
        x, (b, lat, c) = _batch(batch, rec, rng, settings.augmentation)
        logits = net(x)
        loss = loss_fn(logits[0].flatten(0, 1), b.flatten())
        for head, target, weight in ((logits[1], lat, 0.5), (logits[2], c, 0.5)):
            if (target != IGNORE).any():
                loss = loss + weight * loss_fn(head.flatten(0, 1), target.flatten())
        optim.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        optim.step()
        sched.step()
        done = step + 1
        if done % settings.save_every == 0 or done == settings.steps:
            net.eval()
            evaluation = {name: evaluate(rec, *clips) for name, clips in held.items()}
            torch.save(
                {
                    "net": net.state_dict(),
                    "optim": optim.state_dict(),
                    "sched": sched.state_dict(),
                    "mean": torch.from_numpy(np.asarray(mean)),
                    "std": torch.from_numpy(np.asarray(std)),
                    "step": done,
                    "rng": _rng_list(rng),
                    "settings": identity,
                },
                latest,
            )
        if progress is not None:
            progress(done, settings.steps, loss.item(), evaluation if done % settings.save_every == 0 else None)
    net.eval()
    if evaluation is None:
        evaluation = {name: evaluate(rec, *clips) for name, clips in held.items()}
    return rec.save(out / FINAL, recipe), evaluation


def _rng_list(rng: np.random.Generator) -> list[int]:
    """The generator's state as plain ints (a weights-only checkpoint holds no dicts of numpy objects)."""
    s = rng.bit_generator.state
    return [int(s["state"]["state"]), int(s["state"]["inc"]), int(s["has_uint32"]), int(s["uinteger"])]


def _rng_state(values: list[int]) -> dict:
    state, inc, has, value = (int(v) for v in values)
    return {
        "bit_generator": "PCG64",
        "state": {"state": state, "inc": inc},
        "has_uint32": has,
        "uinteger": value,
    }
