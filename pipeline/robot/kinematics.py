"""Batched, differentiable forward kinematics in torch, built from a compiled MuJoCo model.

Follows ``mj_kinematics``: a body's frame is its parent's frame composed with the body's fixed
offset, then each of its joints in turn (free: replace the pose by qpos; hinge: rotate about the
axis through the joint anchor by q - qpos0; slide: translate along the axis by q - qpos0).
Input is the 19-D state of :mod:`pipeline.robot.model`; works on CPU and CUDA in float32/float64.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import torch

from pipeline import rotations as rot
from pipeline.robot.model import Robot

_HINGE = int(mujoco.mjtJoint.mjJNT_HINGE)
_SLIDE = int(mujoco.mjtJoint.mjJNT_SLIDE)
_FREE = int(mujoco.mjtJoint.mjJNT_FREE)


@dataclass(frozen=True)
class _Joint:
    kind: int
    state_index: int  # column of the 19-D state (free: first of 7)
    axis: tuple[float, ...]
    anchor: tuple[float, ...]
    ref: float  # qpos0 of this joint


@dataclass
class BodyPoses:
    pos: torch.Tensor  # (..., nbody, 3) world
    quat: torch.Tensor  # (..., nbody, 4) world, w x y z


class ForwardKinematics(torch.nn.Module):
    """``fk(state)`` → poses of every robot body (in ``robot.body_names`` order)."""

    def __init__(self, robot: Robot, dtype: torch.dtype = torch.float32, device: str | torch.device = "cpu"):
        super().__init__()
        m = robot.model
        self.body_names = robot.body_names
        index_of = {int(b): i for i, b in enumerate(robot.body_ids)}
        state_column = {int(j): 7 + k for k, j in enumerate(robot.joint_ids)}
        self._parents: list[int] = []
        self._joints: list[list[_Joint]] = []
        for b in robot.body_ids:
            self._parents.append(index_of.get(int(m.body_parentid[b]), -1))
            joints = []
            for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]):
                kind = int(m.jnt_type[j])
                if kind == _FREE:
                    column = 0
                elif kind in (_HINGE, _SLIDE):
                    column = state_column[j]
                else:
                    raise ValueError(f"joint {m.joint(j).name!r}: only free, hinge and slide joints are supported")
                joints.append(
                    _Joint(kind, column, tuple(m.jnt_axis[j]), tuple(m.jnt_pos[j]), float(m.qpos0[m.jnt_qposadr[j]]))
                )
            self._joints.append(joints)
        self.register_buffer("local_pos", torch.as_tensor(m.body_pos[robot.body_ids], dtype=dtype, device=device))
        self.register_buffer("local_quat", torch.as_tensor(m.body_quat[robot.body_ids], dtype=dtype, device=device))
        land_idx, land_off = robot.point_indices(robot.description.landmarks)
        foot_idx, foot_off = robot.point_indices(robot.description.feet)
        self.register_buffer("landmark_body", torch.as_tensor(land_idx, device=device))
        self.register_buffer("landmark_offset", torch.as_tensor(land_off, dtype=dtype, device=device))
        self.register_buffer("foot_body", torch.as_tensor(foot_idx, device=device))
        self.register_buffer("foot_offset", torch.as_tensor(foot_off, dtype=dtype, device=device))

    def forward(self, state: torch.Tensor) -> BodyPoses:
        state = state.to(self.local_pos.dtype)
        batch = state.shape[:-1]
        positions: list[torch.Tensor] = []
        quats: list[torch.Tensor] = []
        for i, parent in enumerate(self._parents):
            if parent < 0:
                ppos = torch.zeros(*batch, 3, dtype=state.dtype, device=state.device)
                pquat = torch.zeros(*batch, 4, dtype=state.dtype, device=state.device)
                pquat[..., 0] = 1.0
            else:
                ppos, pquat = positions[parent], quats[parent]
            pos = ppos + rot.rotate(pquat, self.local_pos[i].expand(*batch, 3))
            quat = rot.multiply(pquat, self.local_quat[i].expand(*batch, 4))
            for joint in self._joints[i]:
                if joint.kind == _FREE:
                    pos = state[..., 0:3]
                    quat = rot.normalize(state[..., 3:7])
                    continue
                axis = torch.as_tensor(joint.axis, dtype=state.dtype, device=state.device)
                q = state[..., joint.state_index] - joint.ref
                if joint.kind == _HINGE:
                    anchor_local = torch.as_tensor(joint.anchor, dtype=state.dtype, device=state.device)
                    anchor = pos + rot.rotate(quat, anchor_local.expand(*batch, 3))
                    quat = rot.multiply(quat, rot.from_axis_angle(axis.expand(*batch, 3), q))
                    pos = anchor - rot.rotate(quat, anchor_local.expand(*batch, 3))
                else:
                    pos = pos + rot.rotate(quat, axis.expand(*batch, 3)) * q.unsqueeze(-1)
            positions.append(pos)
            quats.append(quat)
        return BodyPoses(torch.stack(positions, dim=-2), torch.stack(quats, dim=-2))

    def points(self, poses: BodyPoses, body: torch.Tensor, offset: torch.Tensor) -> torch.Tensor:
        """World positions (..., K, 3) of body-fixed points."""
        offset = offset.expand(*poses.pos.shape[:-2], -1, -1)
        return poses.pos[..., body, :] + rot.rotate(poses.quat[..., body, :], offset)

    def landmarks(self, state: torch.Tensor) -> torch.Tensor:
        """World positions (..., K, 3) of the description's 2D-keypoint landmarks."""
        return self.points(self(state), self.landmark_body, self.landmark_offset)

    def feet(self, state: torch.Tensor) -> torch.Tensor:
        """World positions (..., 4, 3) of the foot contact points (FL, FR, RL, RR)."""
        return self.points(self(state), self.foot_body, self.foot_offset)


def mujoco_body_poses(robot: Robot, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Reference implementation: body positions and quaternions from MuJoCo's ``mj_kinematics``."""
    data = mujoco.MjData(robot.model)
    states = np.atleast_2d(states)
    pos = np.empty((len(states), len(robot.body_ids), 3))
    quat = np.empty((len(states), len(robot.body_ids), 4))
    for t, qpos in enumerate(robot.state_to_qpos(states)):
        data.qpos[:] = qpos
        mujoco.mj_kinematics(robot.model, data)
        pos[t] = data.xpos[robot.body_ids]
        quat[t] = data.xquat[robot.body_ids]
    return pos, quat
