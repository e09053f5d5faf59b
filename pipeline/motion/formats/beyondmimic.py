"""BeyondMimic / mjlab motion ``.npz``: fps, joint_pos, joint_vel and world-frame body states.

Bodies are the robot's bodies in MuJoCo order (world excluded), so the root is body 0. We also write
``body_names`` and ``joint_names`` (extra keys that mjlab ignores) so that a reader can check them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.motion.kinematics import body_trajectory
from pipeline.motion.motion import Motion, MotionError
from pipeline.motion.velocity import joint_velocity
from pipeline.robot.model import Robot

KEYS = ("fps", "joint_pos", "joint_vel", "body_pos_w", "body_quat_w", "body_lin_vel_w", "body_ang_vel_w")


def write_beyondmimic(motion: Motion, robot: Robot, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    bodies = body_trajectory(motion, robot)
    with path.open("wb") as fh:
        np.savez(
            fh,
            fps=np.array([motion.fps]),
            joint_pos=motion.joint_pos.astype(np.float32),
            joint_vel=joint_velocity(motion).astype(np.float32),
            body_pos_w=bodies.pos.astype(np.float32),
            body_quat_w=bodies.quat.astype(np.float32),
            body_lin_vel_w=bodies.lin_vel.astype(np.float32),
            body_ang_vel_w=bodies.ang_vel.astype(np.float32),
            body_names=np.array(robot.body_names),
            joint_names=np.array(robot.description.joints),
        )
    return path


def is_beyondmimic(data: np.lib.npyio.NpzFile) -> bool:
    return all(k in data.files for k in KEYS)


def read_beyondmimic(path: str | Path, anchor_body: str = "base") -> Motion:
    with np.load(path, allow_pickle=False) as data:
        if not is_beyondmimic(data):
            missing = [k for k in KEYS if k not in data.files]
            raise MotionError(f"{path}: not a BeyondMimic motion file (missing {missing})")
        anchor = 0
        if "body_names" in data.files:
            names = [str(n) for n in data["body_names"]]
            if anchor_body not in names:
                raise MotionError(f"{path}: anchor body {anchor_body!r} not among {names}")
            anchor = names.index(anchor_body)
        joint_pos = data["joint_pos"]
        if joint_pos.ndim != 2 or joint_pos.shape[1] != 12:
            raise MotionError(f"{path}: joint_pos must be (T, 12), got {joint_pos.shape}")
        return Motion.from_parts(
            data["body_pos_w"][:, anchor],
            data["body_quat_w"][:, anchor],
            joint_pos,
            float(np.ravel(data["fps"])[0]),
            name=Path(path).stem,
            meta={"source_format": "beyondmimic"},
        )
