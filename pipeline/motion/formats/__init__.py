"""Reading and writing motions in every interchange format the project speaks.

``read_motions(path)`` recognises the format from the file itself; conversion from x y z w quaternions
or other joint orders happens here, at the boundary, never further inside the pipeline.
"""

from __future__ import annotations

import zipfile
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pipeline.motion.formats.native import is_native, read_native, write_native
from pipeline.motion.motion import Motion, MotionError

# The other formats load torch and MuJoCo (kinematics, rotations): they are imported where a file of theirs
# is met, so a process that only reads and writes our own motions (a Ray worker, the control plane) stays light.
if TYPE_CHECKING:
    from pipeline.robot.model import Robot


class MotionFormat(StrEnum):
    NATIVE = "native"
    BEYONDMIMIC = "beyondmimic"
    QUAD_IMAGINARIUM = "quad_imaginarium"
    AI4ANIMATION = "ai4animation"


MOTION_SUFFIXES = (".npz", ".pkl", ".txt", ".json")


def read_motions(path: str | Path, anchor_body: str = "base") -> list[Motion]:
    """All motions in a file (a pickle may hold many)."""
    path = Path(path)
    if not path.is_file():
        raise MotionError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        from pipeline.motion.formats.beyondmimic import is_beyondmimic, read_beyondmimic

        try:
            with np.load(path, allow_pickle=False) as data:
                native, beyondmimic = is_native(data), is_beyondmimic(data)
        except (zipfile.BadZipFile, OSError, ValueError) as exc:
            raise MotionError(f"{path}: not a readable npz: {exc}") from exc
        if native:
            return [read_native(path)]
        if beyondmimic:
            return [read_beyondmimic(path, anchor_body)]
        raise MotionError(f"{path}: npz is neither a unimo motion nor a BeyondMimic motion")
    if suffix == ".pkl":
        from pipeline.motion.formats.quad_imaginarium import read_quad_imaginarium

        return read_quad_imaginarium(path)
    if suffix in (".txt", ".json"):
        from pipeline.motion.formats.ai4animation import read_ai4animation

        return [read_ai4animation(path)]
    raise MotionError(f"{path}: unknown motion file type {suffix!r} (expected one of {MOTION_SUFFIXES})")


def _looks_like_motion(path: Path) -> bool:
    if not path.is_file() or path.name.startswith(".") or path.suffix.lower() not in MOTION_SUFFIXES:
        return False
    if path.suffix.lower() in (".txt", ".json"):  # text files in a folder: only JSON objects (AMP clips)
        with path.open("rb") as fh:
            return fh.read(64).lstrip()[:1] == b"{"
    return True


def find_motion_files(paths: list[Path]) -> list[Path]:
    """Expand folders into the motion files they hold (sorted); files named explicitly stay as given."""
    found: list[Path] = []
    for path in paths:
        if path.is_dir():
            found.extend(sorted(p for p in path.rglob("*") if _looks_like_motion(p)))
        else:
            found.append(path)
    return found


def write_motion(motion: Motion, path: str | Path, fmt: MotionFormat, robot: Robot) -> Path:
    if fmt is MotionFormat.NATIVE:
        write_native(motion, path, robot.description.joints)
        return Path(path)
    if fmt is MotionFormat.BEYONDMIMIC:
        from pipeline.motion.formats.beyondmimic import write_beyondmimic

        return write_beyondmimic(motion, robot, path)
    if fmt is MotionFormat.QUAD_IMAGINARIUM:
        from pipeline.motion.formats.quad_imaginarium import write_quad_imaginarium

        return write_quad_imaginarium([motion], robot, path)
    raise MotionError(f"writing {fmt} is not supported; it is an import-only format")


__all__ = [
    "MOTION_SUFFIXES",
    "MotionFormat",
    "find_motion_files",
    "read_motions",
    "write_motion",
]
