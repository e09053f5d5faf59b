"""Levenberg–Marquardt over every frame of a clip at once, for least-squares problems whose residuals each
touch one frame, two neighbouring frames or three (per-frame terms, frame differences, accelerations).

The unknowns are per-frame 19-D states (root position, unit quaternion, joints), moved in an 18-D tangent
space (the quaternion by a rotation vector in the body frame). Because no residual reaches further than two
frames, the normal equations are block-banded (18 × 18 blocks, two off-diagonals), and a block Cholesky over
pairs of frames solves them: a step costs one batched Jacobian of the per-frame terms and a pass down the clip
and back, and a fit converges in tens of steps where first-order descent took hundreds.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from pipeline import rotations as rot

TANGENT = 18  # per-frame unknowns: 3 position, 3 rotation, 12 joints
STENCIL = (1.0, -2.0, 1.0)  # second difference, over frames t-1, t, t+1


@dataclass(frozen=True)
class Problem:
    """``frame(states) → (residuals (..., R), pair_values (..., P))`` row by row, for states (..., T, 19) with
    any leading dimensions: per-frame residuals, and per-frame values whose differences between neighbouring
    frames, weighted by ``pair_weight`` (T-1, P) (frame t-1 → t), are residuals too. ``reweight(residuals)``
    (T, R): factors held fixed over a step (a robust loss as iteratively reweighted least squares).
    ``accel_weight``: the weight of the second difference of the 19-D state. ``cost(states)``: the objective
    itself, which a step must lower to be taken. Frame 0 is held where it is."""

    frame: Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]]
    reweight: Callable[[torch.Tensor], torch.Tensor]
    pair_weight: torch.Tensor
    accel_weight: float
    cost: Callable[[torch.Tensor], torch.Tensor]


def tangent_map(states: torch.Tensor) -> torch.Tensor:
    """d state / d tangent (T, 19, 18): identity on position and joints, ½ q ⊗ (0, e_i) on the quaternion."""
    frames = len(states)
    s = states.new_zeros(frames, 19, TANGENT)
    eye3 = torch.eye(3, dtype=states.dtype, device=states.device)
    s[:, :3, :3] = eye3
    s[:, 7:, 6:] = torch.eye(12, dtype=states.dtype, device=states.device)
    pure = torch.cat([states.new_zeros(3, 1), eye3], dim=1)  # (0, e_i)
    s[:, 3:7, 3:6] = 0.5 * rot.multiply(states[:, None, 3:7], pure[None]).transpose(1, 2)
    return s


def retract(states: torch.Tensor, step: torch.Tensor) -> torch.Tensor:
    """States (..., 19) moved by tangent steps (..., 18)."""
    angle = step[..., 3:6].norm(dim=-1)
    axis = step[..., 3:6] / angle.clamp_min(1e-12).unsqueeze(-1)
    quat = rot.normalize(rot.multiply(states[..., 3:7], rot.from_axis_angle(axis, angle)))
    return torch.cat([states[..., :3] + step[..., :3], quat, states[..., 7:] + step[..., 6:]], dim=-1)


def _frame_jacobians(problem: Problem, states: torch.Tensor):
    """Residuals, pair values and their Jacobians with respect to each frame's own tangent (T, ·, 18), by
    forward differences: every frame's terms depend on that frame alone, so one evaluation of 18 perturbed
    copies of the clip gives them all (in float64 their error, ~1e-7 of a derivative, is far below what a
    Gauss–Newton step needs; the cost that accepts a step is exact)."""
    h = 1e-7
    directions = (torch.eye(TANGENT, dtype=states.dtype, device=states.device) * h)[:, None, :]  # (18, 1, 18)
    residuals, pairs = problem.frame(states)
    moved_res, moved_pair = problem.frame(retract(states.expand(TANGENT, *states.shape), directions))
    jac = lambda moved, at: ((moved - at) / h).permute(1, 2, 0)  # noqa: E731
    return residuals, pairs, jac(moved_res, residuals), jac(moved_pair, pairs)


class _Banded:
    """Normal equations J^T J δ = -J^T r in 18 × 18 blocks: diagonal, first and second off-diagonal."""

    def __init__(self, frames: int, like: torch.Tensor):
        z = lambda n: like.new_zeros(n, TANGENT, TANGENT)  # noqa: E731
        self.blocks = [z(frames), z(max(frames - 1, 0)), z(max(frames - 2, 0))]
        self.gradient = like.new_zeros(frames, TANGENT)

    def add(self, start: int, jacobians: list[torch.Tensor], residual: torch.Tensor) -> None:
        """Residuals (N, R) touching frames start+i, …, start+i+len(jacobians)-1 for i in 0..N-1, with
        Jacobians (N, R, 18) for each of those frames."""
        n = len(residual)
        for a, ja in enumerate(jacobians):
            self.gradient[start + a : start + a + n] += torch.einsum("nrk,nr->nk", ja, residual)
            for b in range(a, len(jacobians)):
                block = torch.einsum("nrk,nrl->nkl", ja, jacobians[b])
                self.blocks[b - a][start + a : start + a + n] += block

    def solve(self, damping: float) -> torch.Tensor:
        """The step for ``H + damping · diag(H)``, frame 0 held (its rows and columns taken out).

        Pairs of frames make a block-tridiagonal system (36 × 36 blocks: no residual reaches three frames
        on), solved by block Cholesky in one pass down the clip and one back."""
        diag, off1, off2 = (b.clone() for b in self.blocks)
        rhs = -self.gradient.clone()
        frames = len(diag)
        eye = torch.eye(TANGENT, dtype=diag.dtype, device=diag.device)
        diag[0], rhs[0] = eye, 0.0
        off1[:1], off2[:1] = 0.0, 0.0
        d = torch.diagonal(diag, dim1=-2, dim2=-1)
        d.mul_(1.0 + damping).add_(1e-9 * d.amax().clamp_min(1.0))
        if frames % 2:  # a free dummy frame makes whole pairs
            diag = torch.cat([diag, eye[None]])
            off1 = torch.cat([off1, torch.zeros_like(eye)[None]])
            off2 = torch.cat([off2, torch.zeros_like(eye)[None]])
            rhs = torch.cat([rhs, torch.zeros_like(rhs[:1])])
        pairs = len(diag) // 2
        zero = torch.zeros_like(eye)
        a = torch.cat(
            [torch.cat([diag[0::2], off1[0::2]], dim=-1), torch.cat([off1[0::2].mT, diag[1::2]], dim=-1)], dim=-2
        )  # (pairs, 36, 36)
        b = torch.cat(  # pair k with pair k+1
            [
                torch.cat([off2[0:-1:2], zero.expand(pairs - 1, -1, -1)], dim=-1),
                torch.cat([off1[1:-1:2], off2[1::2][: pairs - 1]], dim=-1),
            ],
            dim=-2,
        )
        rhs = rhs.reshape(pairs, 2 * TANGENT, 1)
        lower, below, y = [], [None], []
        for k in range(pairs):
            ak, yk = a[k], rhs[k]
            if k:
                m = torch.linalg.solve_triangular(lower[-1], b[k - 1], upper=False).mT
                ak, yk = ak - m @ m.mT, yk - m @ y[-1]
                below.append(m)
            lower.append(torch.linalg.cholesky(ak))
            y.append(torch.linalg.solve_triangular(lower[-1], yk, upper=False))
        x = [None] * pairs
        for k in reversed(range(pairs)):
            yk = y[k] if k == pairs - 1 else y[k] - below[k + 1].mT @ x[k + 1]
            x[k] = torch.linalg.solve_triangular(lower[k].mT, yk, upper=True)
        return torch.cat(x).reshape(-1, TANGENT)[:frames]


def normal_equations(problem: Problem, states: torch.Tensor) -> _Banded:
    frames = len(states)
    residuals, pairs, j_res, j_pair = _frame_jacobians(problem, states)
    w = problem.reweight(residuals)
    eq = _Banded(frames, states)
    eq.add(0, [w[..., None] * j_res], w * residuals)
    if frames > 1 and pairs.shape[1]:
        w = problem.pair_weight
        eq.add(0, [-w[..., None] * j_pair[:-1], w[..., None] * j_pair[1:]], w * (pairs[1:] - pairs[:-1]))
    if frames > 2 and problem.accel_weight > 0:
        w = problem.accel_weight**0.5
        s = tangent_map(states)
        accel = w * (states[2:] - 2 * states[1:-1] + states[:-2])
        eq.add(0, [w * c * s[i : frames - 2 + i] for i, c in enumerate(STENCIL)], accel)
    return eq


def minimise(problem: Problem, states: torch.Tensor, iterations: int, tolerance: float) -> torch.Tensor:
    """At most ``iterations`` accepted Levenberg–Marquardt steps from ``states`` (T, 19); stops early when a
    step lowers the cost by less than ``tolerance`` of it, or when no damping finds a lower cost."""
    damping = 1e-3
    with torch.no_grad():
        cost = float(problem.cost(states))
        for _ in range(iterations):
            eq = normal_equations(problem, states)
            while True:
                candidate = retract(states, eq.solve(damping))
                new = float(problem.cost(candidate))
                if new < cost:
                    break
                damping *= 4.0
                if damping > 1e8:
                    return states
            states, gain, cost = candidate, cost - new, new
            damping = max(damping / 3.0, 1e-9)
            if gain < tolerance * cost:
                break
    return states
