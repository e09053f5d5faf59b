"""Reward, termination and observation terms as plain torch functions of the robot and the reference.

Shapes: N envs, B bodies, J joints. Positions world-frame (m), quaternions w x y z, the anchor is the
robot's root body. "Relative" body targets are the reference bodies moved so that the reference
anchor sits on the robot's anchor (horizontally, and turned by the yaw difference), at the reference's
own height: tracking the pose, not drifting into the reference's absolute place.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from pipeline import rotations as rot
from pipeline.robot.description import TerminationLimits


@dataclass
class Bodies:
    pos: torch.Tensor  # (N, B, 3)
    quat: torch.Tensor  # (N, B, 4)
    # Left out (None) where only poses are needed, as for observations: each is kernels on every step.
    lin_vel: torch.Tensor | None = None  # (N, B, 3)
    ang_vel: torch.Tensor | None = None  # (N, B, 3)


def kernel(error: torch.Tensor, std: float) -> torch.Tensor:
    return torch.exp(-error / std**2)


def yaw_quat(q: torch.Tensor) -> torch.Tensor:
    angle = rot.yaw(q)
    zero = torch.zeros_like(angle)
    return torch.stack([torch.cos(angle / 2), zero, zero, torch.sin(angle / 2)], dim=-1)


def relative_targets(robot: Bodies, ref: Bodies, anchor: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Reference body positions and orientations re-anchored onto the robot (see module doc)."""
    delta = rot.multiply(yaw_quat(robot.quat[:, anchor]), rot.conjugate(yaw_quat(ref.quat[:, anchor])))
    origin = ref.pos[:, anchor].clone()
    origin[:, :2] = robot.pos[:, anchor, :2]
    delta_b = delta[:, None].expand_as(ref.quat)
    pos = origin[:, None] + rot.rotate(delta_b, ref.pos - ref.pos[:, anchor : anchor + 1])
    quat = rot.multiply(delta_b, ref.quat)
    return pos, quat


def tracking_errors(
    robot: Bodies, ref: Bodies, anchor: int, relative: tuple[torch.Tensor, torch.Tensor] | None = None
) -> dict[str, torch.Tensor]:
    """Squared errors behind each tracking reward (N,). ``relative``: ``relative_targets`` where the
    caller has already computed them."""
    rel_pos, rel_quat = relative if relative is not None else relative_targets(robot, ref, anchor)
    ang_robot = rot.rotate_inverse(robot.quat[:, anchor], robot.ang_vel[:, anchor])
    ang_ref = rot.rotate_inverse(ref.quat[:, anchor], ref.ang_vel[:, anchor])
    return {
        "anchor_pos": ((ref.pos[:, anchor] - robot.pos[:, anchor]) ** 2).sum(-1),
        "anchor_ori": rot.angle_between(ref.quat[:, anchor], robot.quat[:, anchor]) ** 2,
        "body_pos": ((rel_pos - robot.pos) ** 2).sum(-1).mean(-1),
        "body_ori": (rot.angle_between(rel_quat, robot.quat) ** 2).mean(-1),
        "body_lin_vel": ((ref.lin_vel - robot.lin_vel) ** 2).sum(-1).mean(-1),
        "body_ang_vel": ((ref.ang_vel - robot.ang_vel) ** 2).sum(-1).mean(-1),
        "anchor_up_vel": (ref.lin_vel[:, anchor, 2] - robot.lin_vel[:, anchor, 2]) ** 2,
        "anchor_pitch_rate": (ang_ref[:, 1] - ang_robot[:, 1]) ** 2,
    }


def joint_limit_violation(joint_pos: torch.Tensor, limits: torch.Tensor, soft: float) -> torch.Tensor:
    """(N,) summed distance beyond the soft limits (a share of the range about its middle)."""
    mid, half = limits.mean(-1), (limits[:, 1] - limits[:, 0]) / 2 * soft
    return (torch.relu(joint_pos - (mid + half)) + torch.relu((mid - half) - joint_pos)).sum(-1)


def projected_gravity(quat: torch.Tensor) -> torch.Tensor:
    down = torch.zeros_like(quat[..., :3])
    down[..., 2] = -1.0
    return rot.rotate_inverse(quat, down)


def terminations(
    robot: Bodies,
    ref: Bodies,
    anchor: int,
    robot_feet: torch.Tensor,
    ref_feet: torch.Tensor,
    end_bodies: torch.Tensor,
    limits: TerminationLimits,
) -> dict[str, torch.Tensor]:
    """(N,) bool per reason: anchor height, orientation (projected gravity), feet and calves height, anchor
    position (the robot has lost the reference)."""
    gravity_gap = (projected_gravity(ref.quat[:, anchor])[:, 2] - projected_gravity(robot.quat[:, anchor])[:, 2]).abs()
    end_gap = torch.cat(
        [
            (ref_feet[..., 2] - robot_feet[..., 2]).abs(),
            (ref.pos[:, end_bodies, 2] - robot.pos[:, end_bodies, 2]).abs(),
        ],
        dim=1,
    )
    return {
        "anchor_height": (ref.pos[:, anchor, 2] - robot.pos[:, anchor, 2]).abs() > limits.anchor_height_m,
        "orientation": gravity_gap > limits.gravity,
        "end_effector": (end_gap > limits.end_effector_height_m).any(-1),
        "anchor_position": (ref.pos[:, anchor] - robot.pos[:, anchor]).norm(dim=-1) > limits.anchor_position_m,
    }


def six_d(q: torch.Tensor) -> torch.Tensor:
    """The first two columns of the rotation matrix, flattened (..., 6): a continuous orientation."""
    return rot.to_matrix(q)[..., :, :2].reshape(*q.shape[:-1], 6)


def anchor_in_robot_frame(robot: Bodies, ref: Bodies, anchor: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The reference anchor's position (N, 3) and orientation (N, 6) seen from the robot's anchor."""
    q = robot.quat[:, anchor]
    pos = rot.rotate_inverse(q, ref.pos[:, anchor] - robot.pos[:, anchor])
    return pos, six_d(rot.multiply(rot.conjugate(q), ref.quat[:, anchor]))


def reference_ahead(robot: Bodies, ref: Bodies, ref_joint_pos: torch.Tensor, anchor: int) -> torch.Tensor:
    """A reference frame ahead as the policy sees it (N, J + 9): its joints, and its anchor's position and
    orientation from the robot's anchor now."""
    return torch.cat([ref_joint_pos, *anchor_in_robot_frame(robot, ref, anchor)], dim=-1)


def bodies_in_anchor_frame(robot: Bodies, anchor: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The robot's bodies seen from its anchor: positions (N, B·3), orientations (N, B·6)."""
    q = robot.quat[:, anchor : anchor + 1].expand_as(robot.quat)
    pos = rot.rotate_inverse(q, robot.pos - robot.pos[:, anchor : anchor + 1])
    ori = six_d(rot.multiply(rot.conjugate(q), robot.quat))
    return pos.flatten(1), ori.flatten(1)
