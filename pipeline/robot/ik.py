"""Batched leg inverse kinematics: joint angles that put each foot on its target, for every frame at once.

Damped Gauss–Newton per leg. A foot depends only on its own leg's three joints, so one forward
kinematics pass per joint kind gives the finite-difference Jacobian of all legs of all frames.
Joint limits are enforced by clamping every step.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from pipeline.robot.kinematics import ForwardKinematics
from pipeline.robot.model import Robot


@dataclass
class IkResult:
    joints: torch.Tensor  # (T, 12)
    residual: torch.Tensor  # (T, 4) foot position error (m)


def solve_feet(
    robot: Robot,
    fk: ForwardKinematics,
    root: torch.Tensor,  # (T, 7) root position + quaternion (w x y z)
    targets: torch.Tensor,  # (T, 4, 3) world foot targets, FL FR RL RR
    initial: torch.Tensor,  # (T, 12) starting joint angles
    iterations: int = 25,
    damping: float = 1e-4,
    margin: float = 0.02,
) -> IkResult:
    dtype = fk.local_pos.dtype
    root, targets = root.to(dtype), targets.to(dtype)
    lo = torch.as_tensor(robot.joint_limits[:, 0] + margin, dtype=dtype)
    hi = torch.as_tensor(robot.joint_limits[:, 1] - margin, dtype=dtype)
    q = initial.to(dtype).clamp(lo, hi).clone()
    eps = 1e-5
    steps = len(q)

    def feet(joints: torch.Tensor) -> torch.Tensor:
        return fk.feet(torch.cat([root.repeat(len(joints) // steps, 1), joints], dim=-1))

    eye = torch.eye(3, dtype=dtype)
    for _ in range(iterations):
        # The joints and their three bumped copies in one forward-kinematics pass: the pass is a chain of small
        # per-body products, so its cost is mostly per call, not per row.
        probes = q.repeat(4, 1, 1)  # (4, T, 12): as they are, then each joint kind bumped
        for k in range(3):
            probes[k + 1, :, k::3] += eps
        at = feet(probes.reshape(4 * steps, 12)).reshape(4, steps, 4, 3)
        current = at[0]
        error = targets - current  # (T, 4, 3)
        jac = ((at[1:] - current) / eps).permute(1, 2, 3, 0)  # [t, leg, xyz, joint-kind]
        jt = jac.transpose(-1, -2)
        step = torch.linalg.solve(jt @ jac + damping * eye, jt @ error.unsqueeze(-1)).squeeze(-1)  # (T, 4, 3)
        step = step.clamp(-0.5, 0.5)
        q = (q + step.reshape(steps, 12)).clamp(lo, hi)
    residual = (targets - feet(q)).norm(dim=-1)
    return IkResult(q, residual)
