"""Full body kinematics of a motion: every robot body's world pose and velocity per frame."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from pipeline.motion.motion import Motion
from pipeline.motion.velocity import angular_velocity, linear_velocity
from pipeline.robot.kinematics import ForwardKinematics
from pipeline.robot.model import Robot


@dataclass(frozen=True)
class BodyTrajectory:
    body_names: tuple[str, ...]  # MuJoCo body order of the robot (world excluded)
    pos: np.ndarray  # (T, B, 3) world
    quat: np.ndarray  # (T, B, 4) world, w x y z
    lin_vel: np.ndarray  # (T, B, 3) world
    ang_vel: np.ndarray  # (T, B, 3) world


def body_trajectory(motion: Motion, robot: Robot, fk: ForwardKinematics | None = None) -> BodyTrajectory:
    fk = fk or ForwardKinematics(robot, dtype=torch.float64)
    with torch.no_grad():
        poses = fk(torch.tensor(motion.states, dtype=torch.float64))
    pos, quat = poses.pos.numpy(), poses.quat.numpy()
    return BodyTrajectory(
        body_names=robot.body_names,
        pos=pos,
        quat=quat,
        lin_vel=linear_velocity(pos, motion.fps),
        ang_vel=angular_velocity(quat, motion.fps),
    )
