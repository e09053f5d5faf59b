"""Quad-Imaginarium release format: a pickle of ``{name: {root_trans_offset (T,3), root_rot (T,4)
x y z w, dof (T,12), pose_aa (T,13,3), fps}}``.

``pose_aa`` holds one axis-angle vector per body in MuJoCo order: the root's world orientation, then
each body's rotation about its own joint (zero for bodies without a joint). Pickles are read with an
unpickler that only admits NumPy arrays and plain containers, never arbitrary code.
"""

from __future__ import annotations

import io
import pickle
from pathlib import Path

import numpy as np

from pipeline import rotations as rot
from pipeline.motion.motion import Motion, MotionError
from pipeline.robot.model import Robot

_ALLOWED = {
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"),
    ("numpy._core.multiarray", "scalar"),
    ("collections", "OrderedDict"),
}


class _SafeUnpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str) -> object:
        if (module, name) not in _ALLOWED:
            raise pickle.UnpicklingError(f"refusing to load {module}.{name} from a motion pickle")
        return super().find_class(module, name)


def pose_axis_angle(motion: Motion, robot: Robot) -> np.ndarray:
    m = robot.model
    out = np.zeros((motion.num_frames, len(robot.body_ids), 3))
    out[:, robot.anchor_index] = rot.np_apply(rot.log, motion.root_quat)
    body_index = {int(b): i for i, b in enumerate(robot.body_ids)}
    for k, joint in enumerate(robot.joint_ids):
        out[:, body_index[int(m.jnt_bodyid[joint])]] = m.jnt_axis[joint] * motion.joint_pos[:, k : k + 1]
    return out


def write_quad_imaginarium(motions: list[Motion], robot: Robot, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {}
    for motion in motions:
        if motion.name in payload:
            raise MotionError(f"two motions named {motion.name!r} in one pickle")
        payload[motion.name] = {
            "root_trans_offset": motion.root_pos.astype(np.float32),
            "root_rot": rot.np_apply(rot.wxyz_to_xyzw, motion.root_quat).astype(np.float32),
            "dof": motion.joint_pos.astype(np.float32),
            "pose_aa": pose_axis_angle(motion, robot).astype(np.float32),
            "fps": motion.fps,
        }
    path.write_bytes(pickle.dumps(payload, protocol=4))
    return path


def read_quad_imaginarium(path: str | Path) -> list[Motion]:
    try:
        payload = _SafeUnpickler(io.BytesIO(Path(path).read_bytes())).load()
    except (pickle.UnpicklingError, EOFError, AttributeError, ValueError) as exc:
        raise MotionError(f"{path}: not a readable motion pickle: {exc}") from exc
    if not isinstance(payload, dict):
        raise MotionError(f"{path}: expected a dict of motions, got {type(payload).__name__}")
    motions = []
    for name, clip in payload.items():
        try:
            root = np.asarray(clip["root_trans_offset"], dtype=np.float64)
            quat = rot.np_apply(rot.xyzw_to_wxyz, np.asarray(clip["root_rot"], dtype=np.float64))
            dof = np.asarray(clip["dof"], dtype=np.float64)
            fps = float(clip.get("fps", 24))
        except (KeyError, TypeError) as exc:
            raise MotionError(f"{path}: clip {name!r} lacks root_trans_offset/root_rot/dof: {exc}") from exc
        if dof.ndim != 2 or dof.shape[1] != 12:
            raise MotionError(f"{path}: clip {name!r}: dof must be (T, 12), got {dof.shape}")
        motions.append(
            Motion.from_parts(root, quat, dof, fps, name=str(name), meta={"source_format": "quad_imaginarium"})
        )
    return motions
