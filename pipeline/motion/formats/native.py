"""The project's own motion file: one ``.npz`` with the 19-D states, fps, name and JSON metadata."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pipeline.motion.motion import Motion, MotionError

FORMAT_TAG = "unimo.motion/1"


def write_native(motion: Motion, path: str | Path, joint_names: tuple[str, ...] = ()) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as fh:
        np.savez_compressed(
            fh,
            format=np.array(FORMAT_TAG),
            states=motion.states,
            fps=np.array(motion.fps),
            name=np.array(motion.name),
            joint_names=np.array(joint_names, dtype=str),
            meta=np.array(json.dumps(motion.meta, sort_keys=True)),
        )
    return path


def is_native(data: np.lib.npyio.NpzFile) -> bool:
    return "format" in data.files and str(data["format"]) == FORMAT_TAG


def read_native(path: str | Path) -> Motion:
    with np.load(path, allow_pickle=False) as data:
        if not is_native(data):
            raise MotionError(f"{path}: not a {FORMAT_TAG} file")
        return Motion(data["states"], float(data["fps"]), str(data["name"]), json.loads(str(data["meta"])))
