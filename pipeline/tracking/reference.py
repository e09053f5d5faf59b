"""Reference motions on the simulation device: joint and body targets per frame, several motions packed.

Frames of all motions are concatenated; an env tracks motion ``m`` at frame ``t`` through the global
index ``start[m] + t``. Body quantities are world-frame, bodies in the robot's MuJoCo order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from pipeline.motion import Motion
from pipeline.motion.kinematics import body_trajectory
from pipeline.motion.resample import resample
from pipeline.motion.velocity import joint_velocity
from pipeline.robot.model import Robot

POLICY_FPS = 50.0


@dataclass
class ReferenceMotions:
    names: list[str]
    start: torch.Tensor  # (M,) first global frame of each motion
    length: torch.Tensor  # (M,) frames
    joint_pos: torch.Tensor  # (F, J)
    joint_vel: torch.Tensor  # (F, J)
    body_pos: torch.Tensor  # (F, B, 3)
    body_quat: torch.Tensor  # (F, B, 4) w x y z
    body_lin_vel: torch.Tensor  # (F, B, 3)
    body_ang_vel: torch.Tensor  # (F, B, 3)
    root_state: torch.Tensor  # (F, 19) the states themselves
    path_length: list[float]  # (M,) metres the root travels in each motion

    @staticmethod
    def build(robot: Robot, motions: list[Motion], device: str | torch.device) -> ReferenceMotions:
        parts: dict[str, list[np.ndarray]] = {k: [] for k in ("jp", "jv", "bp", "bq", "bl", "ba", "st")}
        lengths = []
        for motion in motions:
            if abs(motion.fps - POLICY_FPS) > 1e-6:
                motion = resample(motion, POLICY_FPS)
            if motion.num_frames < 2:
                raise ValueError(f"motion {motion.name!r} is too short to track ({motion.num_frames} frame)")
            bodies = body_trajectory(motion, robot)
            parts["jp"].append(motion.joint_pos)
            parts["jv"].append(joint_velocity(motion))
            parts["bp"].append(bodies.pos)
            parts["bq"].append(bodies.quat)
            parts["bl"].append(bodies.lin_vel)
            parts["ba"].append(bodies.ang_vel)
            parts["st"].append(motion.states)
            lengths.append(motion.num_frames)

        def cat(key: str) -> torch.Tensor:
            return torch.as_tensor(np.concatenate(parts[key]), dtype=torch.float32, device=device)

        length = torch.tensor(lengths, device=device)
        return ReferenceMotions(
            names=[m.name for m in motions],
            start=torch.cumsum(length, 0) - length,
            length=length,
            joint_pos=cat("jp"),
            joint_vel=cat("jv"),
            body_pos=cat("bp"),
            body_quat=cat("bq"),
            body_lin_vel=cat("bl"),
            body_ang_vel=cat("ba"),
            root_state=cat("st"),
            path_length=[float(np.linalg.norm(np.diff(st[:, :3], axis=0), axis=1).sum()) for st in parts["st"]],
        )

    def index(self, motion: torch.Tensor, frame: torch.Tensor) -> torch.Tensor:
        return self.start[motion] + torch.minimum(frame, self.length[motion] - 1)
