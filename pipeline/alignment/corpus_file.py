"""A recogniser corpus on disk: made once (choreography is the slow part), trained on many times.

``corpus.npz``: ``states`` (N, 19) float32 of every clip back to back at 50 Hz, ``frames`` (clips,) their
lengths, the label arrays back to back at FEATURE_FPS with ``label_frames`` (clips,), and ``programs`` (JSON:
each clip's behaviour calls) with ``settings`` (JSON: how the corpus was made).
"""

from __future__ import annotations

import json
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from pipeline.alignment.corpus import CorpusSettings, FrameLabels, make_corpus
from pipeline.motion.motion import Motion
from pipeline.prompts.proposal import BehaviourCall
from pipeline.robot.model import load_robot

CORPUS_FILE = "corpus.npz"
FPS = 50.0


def _part(args: tuple[str, CorpusSettings]) -> list[tuple[Motion, FrameLabels]]:
    robot, settings = args
    return make_corpus(load_robot(robot), settings)


def write_corpus(out: Path, settings: CorpusSettings, robot: str = "go2", workers: int = 1) -> Path:
    """Make the corpus in ``workers`` processes (each its own seed stream) and write it."""
    parts = [
        replace(settings, clips=len(range(i, settings.clips, workers)), seed=settings.seed * 1000 + i)
        for i in range(workers)
    ]
    if workers == 1:
        clips = _part((robot, parts[0]))
    else:
        with ProcessPoolExecutor(workers) as pool:
            clips = [c for part in pool.map(_part, [(robot, p) for p in parts]) for c in part]
    out.mkdir(parents=True, exist_ok=True)
    path = out / CORPUS_FILE
    np.savez_compressed(
        path,
        states=np.concatenate([m.states for m, _ in clips]).astype(np.float32),
        frames=np.array([m.num_frames for m, _ in clips]),
        behaviour=np.concatenate([lab.behaviour for _, lab in clips]).astype(np.int16),
        lateral=np.concatenate([lab.lateral for _, lab in clips]).astype(np.int16),
        count=np.concatenate([lab.count for _, lab in clips]).astype(np.int16),
        label_frames=np.array([len(lab.behaviour) for _, lab in clips]),
        programs=json.dumps([m.meta["calls"] for m, _ in clips]),
        settings=json.dumps({**asdict(settings), "robot": robot, "workers": workers}),
    )
    return path


def read_corpus(path: Path) -> tuple[list[tuple[Motion, FrameLabels]], list[tuple[BehaviourCall, ...]], dict]:
    with np.load(path / CORPUS_FILE if path.is_dir() else path) as z:
        states = np.split(z["states"].astype(np.float64), np.cumsum(z["frames"])[:-1])
        cut = np.cumsum(z["label_frames"])[:-1]
        labels = [np.split(z[k].astype(np.int64), cut) for k in ("behaviour", "lateral", "count")]
        programs = [tuple(BehaviourCall(**c) for c in p) for p in json.loads(str(z["programs"]))]
        settings = json.loads(str(z["settings"]))
    clips = [(Motion(s, FPS), FrameLabels(b, lat, c)) for s, b, lat, c in zip(states, *labels, strict=True)]
    return clips, programs, settings
