"""The project's own motion file: one ``.npz`` with the 19-D states, fps, name and JSON metadata."""

from __future__ import annotations

import json
from pathlib import Path
from typing import BinaryIO

import numpy as np

from pipeline.motion.motion import Motion, MotionError

FORMAT_TAG = "unimo.motion/1"


def write_native(motion: Motion, target: str | Path | BinaryIO, joint_names: tuple[str, ...] = ()) -> None:
    """Write to a path or to an open binary file (e.g. a buffer bound for the artifact store)."""
    if not hasattr(target, "write"):
        path = Path(target)  # type: ignore[arg-type]
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("wb") as fh:
            write_native(motion, fh, joint_names)
        return
    np.savez_compressed(
        target,
        format=np.array(FORMAT_TAG),
        states=motion.states,
        fps=np.array(motion.fps),
        name=np.array(motion.name),
        joint_names=np.array(joint_names, dtype=str),
        meta=np.array(json.dumps(motion.meta, sort_keys=True)),
    )


def is_native(data: np.lib.npyio.NpzFile) -> bool:
    return "format" in data.files and str(data["format"]) == FORMAT_TAG


def read_native(source: str | Path | BinaryIO) -> Motion:
    path = getattr(source, "name", source)
    with np.load(source, allow_pickle=False) as data:
        if not is_native(data):
            raise MotionError(f"{path}: not a {FORMAT_TAG} file")
        return Motion(data["states"], float(data["fps"]), str(data["name"]), json.loads(str(data["meta"])))
