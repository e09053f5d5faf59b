"""A recogniser corpus on disk: made once (choreography and extraction are the slow parts), trained on many times.

``corpus.npz``: ``states`` (N, 19) float32 of every clip back to back at 50 Hz, ``frames`` (clips,) their
lengths, the label arrays back to back at FEATURE_FPS with ``label_frames`` (clips,), ``programs`` (JSON:
each clip's behaviour calls) and ``settings`` (JSON: how the corpus was made, with its ``kind``). An extracted
corpus also keeps ``indices`` (which of its clips are in) and ``skipped`` (JSON: index → why not), so that an
interrupted run resumes where it stopped; ``read_corpus`` then reports how many of its clips were
``finished`` (made or skipped: a recipe names that many).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from pipeline.alignment.corpus import CorpusSettings, FrameLabels, make_corpus
from pipeline.alignment.extracted_corpus import ExtractedClip, ExtractedCorpusSettings, Take, make_extracted_clips
from pipeline.motion.motion import Motion
from pipeline.prompts.proposal import BehaviourCall
from pipeline.robot.model import load_robot

CORPUS_FILE = "corpus.npz"
FPS = 50.0


def _part(args: tuple[str, CorpusSettings]) -> list[tuple[Motion, FrameLabels]]:
    robot, settings = args
    return make_corpus(load_robot(robot), settings)


def write_corpus(out: Path, settings: CorpusSettings, robot: str = "go2", workers: int = 1) -> Path:
    """Make the choreographed corpus in ``workers`` processes (each its own seed stream) and write it."""
    parts = [
        replace(settings, clips=len(range(i, settings.clips, workers)), seed=settings.seed * 1000 + i)
        for i in range(workers)
    ]
    if workers == 1:
        clips = _part((robot, parts[0]))
    else:
        with ProcessPoolExecutor(workers) as pool:
            clips = [c for part in pool.map(_part, [(robot, p) for p in parts]) for c in part]
    made = {**asdict(settings), "kind": "choreographed", "robot": robot, "workers": workers}
    return _save(out / CORPUS_FILE, clips, made)


def write_extracted_corpus(
    out: Path,
    settings: ExtractedCorpusSettings,
    takes: tuple[Take, ...],
    keypoints: Path,
    robot: str = "go2",
    workers: int = 2,
    save_every: int = 10,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Film and extract the corpus (``pipeline.alignment.extracted_corpus``), writing it every ``save_every``
    clips; a folder that already holds part of the same corpus is completed (or extended to more clips), one of
    another is refused."""
    path = out / CORPUS_FILE
    made = {**asdict(settings), "kind": "extracted", "takes": [asdict(t) for t in takes], "robot": robot}
    clips: dict[int, tuple[Motion, FrameLabels]] = {}
    skipped: dict[int, str] = {}
    if path.exists():
        before = read_corpus(path)[2]
        before.pop("finished", None)  # how far it got, not how it was made
        if {**before, "clips": settings.clips} != made:
            raise ValueError(
                f"{path} holds a corpus made with other settings: {before}; complete it or use another folder"
            )
        clips, skipped = _read_extracted(path)
    todo = [i for i in range(settings.clips) if i not in clips and i not in skipped]
    out.mkdir(parents=True, exist_ok=True)

    def done(clip: ExtractedClip) -> None:
        if clip.motion is None:
            skipped[clip.index] = clip.skipped
        else:
            clips[clip.index] = (clip.motion, clip.labels)
        finished = len(clips) + len(skipped)
        if finished % save_every == 0:
            _save(path, [clips[i] for i in sorted(clips)], made, sorted(clips), skipped)
        if progress is not None:
            progress(finished, settings.clips)

    if todo:
        make_extracted_clips(todo, settings, takes, keypoints, workers, robot, done)
    return _save(path, [clips[i] for i in sorted(clips)], made, sorted(clips), skipped)


def _save(
    path: Path,
    clips: list[tuple[Motion, FrameLabels]],
    made: dict,
    indices: list[int] | None = None,
    skipped: dict[int, str] | None = None,
) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    extra = {} if indices is None else {"indices": np.array(indices, dtype=np.int64), "skipped": json.dumps(skipped)}
    partial = path.with_suffix(".partial.npz")  # written whole, then renamed: an interrupted save loses nothing
    np.savez_compressed(
        partial,
        states=np.concatenate([m.states for m, _ in clips]).astype(np.float32) if clips else np.zeros((0, 19)),
        frames=np.array([m.num_frames for m, _ in clips], dtype=np.int64),
        behaviour=np.concatenate([lab.behaviour for _, lab in clips]).astype(np.int16) if clips else np.zeros(0),
        lateral=np.concatenate([lab.lateral for _, lab in clips]).astype(np.int16) if clips else np.zeros(0),
        count=np.concatenate([lab.count for _, lab in clips]).astype(np.int16) if clips else np.zeros(0),
        label_frames=np.array([len(lab.behaviour) for _, lab in clips], dtype=np.int64),
        programs=json.dumps([m.meta["calls"] for m, _ in clips]),
        settings=json.dumps(made),
        **extra,
    )
    partial.replace(path)
    return path


def read_corpus(path: Path) -> tuple[list[tuple[Motion, FrameLabels]], list[tuple[BehaviourCall, ...]], dict]:
    """A corpus's clips, their programs and how it was made."""
    with np.load(path / CORPUS_FILE if path.is_dir() else path) as z:
        states = np.split(z["states"].astype(np.float64), np.cumsum(z["frames"])[:-1])
        cut = np.cumsum(z["label_frames"])[:-1]
        labels = [np.split(z[k].astype(np.int64), cut) for k in ("behaviour", "lateral", "count")]
        programs = [tuple(BehaviourCall(**c) for c in p) for p in json.loads(str(z["programs"]))]
        settings = json.loads(str(z["settings"]))
        if "indices" in z:
            settings["finished"] = len(z["indices"]) + len(json.loads(str(z["skipped"])))
    if not programs:
        return [], [], settings
    clips = [(Motion(s, FPS), FrameLabels(b, lat, c)) for s, b, lat, c in zip(states, *labels, strict=True)]
    return clips, programs, settings


def _read_extracted(path: Path) -> tuple[dict[int, tuple[Motion, FrameLabels]], dict[int, str]]:
    clips, programs, _ = read_corpus(path)
    with np.load(path) as z:
        indices = [int(i) for i in z["indices"]]
        skipped = {int(k): v for k, v in json.loads(str(z["skipped"])).items()}
    kept = {
        i: (m.with_meta(calls=[asdict(c) for c in p]), lab)
        for i, (m, lab), p in zip(indices, clips, programs, strict=True)
    }
    return kept, skipped
