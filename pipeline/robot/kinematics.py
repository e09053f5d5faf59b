"""Batched, differentiable forward kinematics in torch, built from a compiled MuJoCo model.

Follows ``mj_kinematics``: a body's frame is its parent's frame composed with the body's fixed
offset, then each of its joints in turn (free: replace the pose by qpos; hinge: rotate about the
axis through the joint anchor by q - qpos0).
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
_FREE = int(mujoco.mjtJoint.mjJNT_FREE)


@dataclass
class BodyPoses:
    pos: torch.Tensor  # (..., nbody, 3) world
    quat: torch.Tensor  # (..., nbody, 4) world, w x y z


@dataclass(frozen=True)
class _Step:
    """A body's fixed offset with its first joint, or one more joint of the same body: the tree unrolled so
    that each step turns about at most one joint."""

    parent: int  # index of the parent step, -1 for the world
    body: int  # robot body index
    offset: bool  # the body's first step: its fixed offset from the parent comes first
    kind: int = -1  # joint type, -1 for none
    state_index: int = -1  # column of the state (free: first of 7)
    axis: tuple[float, ...] = (0.0, 0.0, 1.0)
    anchor: tuple[float, ...] = (0.0, 0.0, 0.0)
    ref: float = 0.0  # qpos0 of this joint


def _unroll(robot: Robot) -> list[_Step]:
    """Steps in body order (a parent's steps before its children's)."""
    m = robot.model
    index_of = {int(b): i for i, b in enumerate(robot.body_ids)}
    state_column = {int(j): 7 + k for k, j in enumerate(robot.joint_ids)}
    steps: list[_Step] = []
    last_of_body: dict[int, int] = {}
    for i, b in enumerate(robot.body_ids):
        parent = last_of_body.get(index_of.get(int(m.body_parentid[b]), -1), -1)
        joints = range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b])
        if not joints:
            steps.append(_Step(parent, i, offset=True))
        for n, j in enumerate(joints):
            kind = int(m.jnt_type[j])
            if kind == _FREE:
                column = 0
            elif kind == _HINGE:
                column = state_column[j]
            else:
                raise ValueError(f"joint {m.joint(j).name!r}: only free and hinge joints are supported")
            steps.append(
                _Step(parent, i, n == 0, kind, column, tuple(m.jnt_axis[j]), tuple(m.jnt_pos[j]),
                      float(m.qpos0[m.jnt_qposadr[j]]))
            )  # fmt: skip
            parent = len(steps) - 1
        last_of_body[i] = len(steps) - 1
    return steps


class ForwardKinematics(torch.nn.Module):
    """``fk(state)`` → poses of every robot body (in ``robot.body_names`` order).

    Follows ``mj_kinematics`` with all bodies of one depth in the tree computed together (a Go2's hips,
    thighs and calves are three depths of four legs each): a call is a few dozen tensor ops however many
    bodies the robot has. The fit and the choreographer call it hundreds of times on small batches, where
    the count of ops, not the arithmetic, is the cost.
    """

    def __init__(self, robot: Robot, dtype: torch.dtype = torch.float32, device: str | torch.device = "cpu"):
        super().__init__()
        m = robot.model
        self.body_names = robot.body_names
        unrolled = _unroll(robot)
        depth: list[int] = []
        for step in unrolled:
            depth.append(0 if step.parent < 0 else depth[step.parent] + 1)
        order = sorted(range(len(unrolled)), key=lambda i: (depth[i], i))
        slot = {old: new for new, old in enumerate(order)}
        steps = [unrolled[i] for i in order]
        first = [sum(x < d for x in depth) for d in range(max(depth) + 1)]
        # (start, stop) of each depth's steps; a step's parent is a slot of the depth before.
        self._levels = list(zip(first, [*first[1:], len(steps)], strict=True))
        parent_in_level = [slot[s.parent] - first[depth[s.parent]] if s.parent >= 0 else 0 for s in steps]
        free = [s.kind == _FREE for s in steps]
        if any(f and s.parent >= 0 for f, s in zip(free, steps, strict=True)):
            raise ValueError("a free joint is only supported on a body whose parent is the world")
        self._has_free = any(free)
        self._anchored = [any(any(s.anchor) for s in steps[a:b]) for a, b in self._levels]
        body_step: dict[int, int] = {}
        for i, s in enumerate(steps):
            body_step[s.body] = i  # a body's pose is its last step's
        width = 7 + len(robot.joint_ids)  # a step without a hinge reads a zero appended to the state

        def buffer(name: str, values, dtype_=None) -> None:
            self.register_buffer(name, torch.as_tensor(np.asarray(values), dtype=dtype_, device=device))

        ids = robot.body_ids
        buffer("parent", parent_in_level)
        buffer("local_pos", [m.body_pos[ids[s.body]] if s.offset else (0.0, 0.0, 0.0) for s in steps], dtype)
        buffer("local_quat", [m.body_quat[ids[s.body]] if s.offset else (1.0, 0.0, 0.0, 0.0) for s in steps], dtype)
        buffer("axis", [s.axis for s in steps], dtype)
        buffer("anchor", [s.anchor for s in steps], dtype)
        buffer("hinge_ref", [s.ref if s.kind == _HINGE else 0.0 for s in steps], dtype)
        buffer("hinge_column", [s.state_index if s.kind == _HINGE else width for s in steps])
        buffer("free", [[f] for f in free])
        buffer("body_step", [body_step[b] for b in range(len(ids))])
        land_idx, land_off = robot.point_indices(robot.description.landmarks)
        foot_idx, foot_off = robot.point_indices(robot.description.feet)
        buffer("landmark_body", land_idx)
        buffer("landmark_offset", land_off, dtype)
        buffer("foot_body", foot_idx)
        buffer("foot_offset", foot_off, dtype)

    def forward(self, state: torch.Tensor) -> BodyPoses:
        state = state.to(self.local_pos.dtype)
        batch = state.shape[:-1]
        padded = torch.cat([state, state.new_zeros(*batch, 1)], dim=-1)
        hinge = padded[..., self.hinge_column] - self.hinge_ref  # (..., steps)
        positions: list[torch.Tensor] = []
        quats: list[torch.Tensor] = []
        for depth, (a, b) in enumerate(self._levels):
            if depth == 0:
                ppos = state.new_zeros(*batch, b - a, 3)
                pquat = torch.cat([state.new_ones(*batch, b - a, 1), ppos], dim=-1)
            else:
                ppos, pquat = positions[-1][..., self.parent[a:b], :], quats[-1][..., self.parent[a:b], :]
            pos = ppos + rot.rotate(pquat, self.local_pos[a:b].expand_as(ppos))
            quat = rot.multiply(pquat, self.local_quat[a:b])
            turn = rot.from_axis_angle(self.axis[a:b], hinge[..., a:b])
            if self._anchored[depth]:  # a hinge turns about its anchor, not the body's origin
                anchor = self.anchor[a:b].expand_as(pos)
                pos = pos + rot.rotate(quat, anchor)
                quat = rot.multiply(quat, turn)
                pos = pos - rot.rotate(quat, anchor)
            else:
                quat = rot.multiply(quat, turn)
            if depth == 0 and self._has_free:  # the root's pose is the state's
                free = self.free[a:b]
                pos = torch.where(free, state[..., None, 0:3], pos)
                quat = torch.where(free, rot.normalize(state[..., None, 3:7]), quat)
            positions.append(pos)
            quats.append(quat)
        pos, quat = torch.cat(positions, dim=-2), torch.cat(quats, dim=-2)
        return BodyPoses(pos[..., self.body_step, :], quat[..., self.body_step, :])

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
