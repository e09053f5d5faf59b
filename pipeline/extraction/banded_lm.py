"""Levenberg–Marquardt over every frame of a clip at once, for least-squares problems whose residuals each
touch one frame, two neighbouring frames or three (per-frame terms, frame differences, accelerations); several
clips at once, packed along a leading dimension and padded to the longest, each with its own damping and stop.

The unknowns are per-frame 19-D states (root position, unit quaternion, joints), moved in an 18-D tangent
space (the quaternion by a rotation vector in the body frame). Because no residual reaches further than two
frames, the normal equations are block-banded (18 × 18 blocks, two off-diagonals), and a block Cholesky over
pairs of frames solves them: a step costs one batched Jacobian of the per-frame terms and a pass down the clip
and back, and a fit converges in tens of steps where first-order descent took hundreds. Packed clips share
every launch of a step, which is what a GPU needs (one clip is launch-bound there).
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
    """Least squares over packed clips, states (B, T, 19).

    ``frame(states) → (residuals (..., B, T, R), pair_values (..., B, T, P))`` for states (..., B, T, 19) with any
    further leading dimensions: per-frame residuals, and per-frame values whose differences between neighbouring
    frames, weighted by ``pair_weight`` (B, T-1, P) (frame t → t+1), are residuals too. ``reweight(residuals)``
    (B, T, R): factors held fixed over a step (a robust loss as iteratively reweighted least squares).
    ``accel_weight`` (B, T-2): the weight of the second difference of the 19-D state over frames t, t+1, t+2.
    ``cost(states)`` (B,): each clip's objective itself, which a step must lower to be taken. ``free`` (B, T):
    the frames a step moves; the others (a clip's anchored first frame, the padding after a short clip) are
    held where they are, and no weight may join a held padding frame to a free one."""

    frame: Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]]
    reweight: Callable[[torch.Tensor], torch.Tensor]
    pair_weight: torch.Tensor
    accel_weight: torch.Tensor
    cost: Callable[[torch.Tensor], torch.Tensor]
    free: torch.Tensor


def tangent_map(states: torch.Tensor) -> torch.Tensor:
    """d state / d tangent (..., 19, 18): identity on position and joints, ½ q ⊗ (0, e_i) on the quaternion."""
    s = states.new_zeros(*states.shape[:-1], 19, TANGENT)
    eye3 = torch.eye(3, dtype=states.dtype, device=states.device)
    s[..., :3, :3] = eye3
    s[..., 7:, 6:] = torch.eye(12, dtype=states.dtype, device=states.device)
    pure = torch.cat([states.new_zeros(3, 1), eye3], dim=1)  # (0, e_i)
    s[..., 3:7, 3:6] = 0.5 * rot.multiply(states[..., None, 3:7], pure).transpose(-1, -2)
    return s


def retract(states: torch.Tensor, step: torch.Tensor) -> torch.Tensor:
    """States (..., 19) moved by tangent steps (..., 18)."""
    angle = step[..., 3:6].norm(dim=-1)
    axis = step[..., 3:6] / angle.clamp_min(1e-12).unsqueeze(-1)
    quat = rot.normalize(rot.multiply(states[..., 3:7], rot.from_axis_angle(axis, angle)))
    return torch.cat([states[..., :3] + step[..., :3], quat, states[..., 7:] + step[..., 6:]], dim=-1)


def _frame_jacobians(problem: Problem, states: torch.Tensor):
    """Residuals, pair values and their Jacobians with respect to each frame's own tangent (B, T, ·, 18), by
    forward differences: every frame's terms depend on that frame alone, so one evaluation of 18 perturbed
    copies of the clips gives them all (in float64 their error, ~1e-7 of a derivative, is far below what a
    Gauss–Newton step needs; the cost that accepts a step is exact)."""
    h = 1e-7
    directions = (torch.eye(TANGENT, dtype=states.dtype, device=states.device) * h)[:, None, None, :]
    residuals, pairs = problem.frame(states)
    moved_res, moved_pair = problem.frame(retract(states.expand(TANGENT, *states.shape), directions))
    jac = lambda moved, at: ((moved - at) / h).movedim(0, -1)  # noqa: E731
    return residuals, pairs, jac(moved_res, residuals), jac(moved_pair, pairs)


class _Banded:
    """Normal equations J^T J δ = -J^T r of packed clips in 18 × 18 blocks (B, ·, 18, 18): diagonal, first and
    second off-diagonal."""

    def __init__(self, clips: int, frames: int, like: torch.Tensor):
        z = lambda n: like.new_zeros(clips, n, TANGENT, TANGENT)  # noqa: E731
        self.blocks = [z(frames), z(max(frames - 1, 0)), z(max(frames - 2, 0))]
        self.gradient = like.new_zeros(clips, frames, TANGENT)

    def add(self, start: int, jacobians: list[torch.Tensor], residual: torch.Tensor) -> None:
        """Residuals (B, N, R) touching frames start+i, …, start+i+len(jacobians)-1 for i in 0..N-1, with
        Jacobians (B, N, R, 18) for each of those frames."""
        n = residual.shape[1]
        for a, ja in enumerate(jacobians):
            self.gradient[:, start + a : start + a + n] += torch.einsum("bnrk,bnr->bnk", ja, residual)
            for b in range(a, len(jacobians)):
                block = torch.einsum("bnrk,bnrl->bnkl", ja, jacobians[b])
                self.blocks[b - a][:, start + a : start + a + n] += block

    def solve(self, damping: torch.Tensor, free: torch.Tensor) -> torch.Tensor:
        """Each clip's step for ``H + damping · diag(H)`` (damping (B,)), the frames not ``free`` (B, T) held
        (their rows and columns taken out).

        Pairs of frames make a block-tridiagonal system (36 × 36 blocks: no residual reaches three frames
        on), solved by block cyclic reduction."""
        diag, off1, off2 = (b.clone() for b in self.blocks)
        clips, frames = free.shape
        eye = torch.eye(TANGENT, dtype=diag.dtype, device=diag.device)
        held = ~free
        diag[held] = eye
        rhs = torch.where(held[..., None], 0.0, -self.gradient)
        off1 *= (free[:, :-1] & free[:, 1:])[..., None, None]
        off2 *= (free[:, :-2] & free[:, 2:])[..., None, None]
        d = torch.diagonal(diag, dim1=-2, dim2=-1)
        d.mul_(1.0 + damping[:, None, None]).add_(1e-9 * d.amax(dim=(1, 2), keepdim=True).clamp_min(1.0))
        if frames % 2:  # a free dummy frame makes whole pairs
            pad = lambda x, fill: torch.cat([x, fill.expand(clips, 1, *x.shape[2:])], dim=1)  # noqa: E731
            diag, off1, off2 = pad(diag, eye), pad(off1, torch.zeros_like(eye)), pad(off2, torch.zeros_like(eye))
            rhs = pad(rhs, rhs.new_zeros(TANGENT))
        pairs = diag.shape[1] // 2
        zero = torch.zeros_like(eye).expand(clips, pairs - 1, -1, -1)
        a = torch.cat(
            [torch.cat([diag[:, 0::2], off1[:, 0::2]], dim=-1), torch.cat([off1[:, 0::2].mT, diag[:, 1::2]], dim=-1)],
            dim=-2,
        )  # (B, pairs, 36, 36)
        b = torch.cat(  # pair k with pair k+1
            [
                torch.cat([off2[:, 0:-1:2], zero], dim=-1),
                torch.cat([off1[:, 1:-1:2], off2[:, 1::2][:, : pairs - 1]], dim=-1),
            ],
            dim=-2,
        )
        rhs = rhs.reshape(clips, pairs, 2 * TANGENT, 1)
        return _cyclic_reduction(a, b, rhs).reshape(clips, -1, TANGENT)[:, :frames]


def _cyclic_reduction(a: torch.Tensor, b: torch.Tensor, r: torch.Tensor) -> torch.Tensor:
    """x of a symmetric positive-definite block-tridiagonal system, rows i: b[i-1]^T x[i-1] + a[i] x[i] + b[i] x[i+1]
    = r[i], with a (B, n, m, m), b (B, n-1, m, m) and r (B, n, m, k).

    Block cyclic reduction: the odd rows are eliminated all at once, which leaves a system of the same form
    in the even rows (Schur complements of a positive-definite matrix: still positive definite), solved the same
    way; then the odd unknowns follow from their neighbours. log2(n) levels of batched operations, where a
    pass down the rows and back takes n steps one after the other: on a GPU every step is a few launches."""
    n = a.shape[1]
    if n == 1:
        return torch.cholesky_solve(r, torch.linalg.cholesky(a))
    odd, even = n // 2, (n + 1) // 2
    left = b[:, 0::2][:, :odd]  # odd row i meets row i-1 through b[i-1]^T
    right = torch.cat([b[:, 1::2], torch.zeros_like(b[:, :1]).expand(-1, odd - len(b[0, 1::2]), -1, -1)], dim=1)
    m = a.shape[-1]
    solved = torch.cholesky_solve(torch.cat([left.mT, right, r[:, 1::2]], dim=-1), torch.linalg.cholesky(a[:, 1::2]))
    x_left, y_right, z = solved[..., :m], solved[..., m : 2 * m], solved[..., 2 * m :]  # a_i^-1 times each
    a_even, r_even = a[:, 0::2].clone(), r[:, 0::2].clone()
    a_even[:, :odd] -= left @ x_left
    r_even[:, :odd] -= left @ z
    a_even[:, 1:] -= (right.mT @ y_right)[:, : even - 1]
    r_even[:, 1:] -= (right.mT @ z)[:, : even - 1]
    b_even = -(left @ y_right)[:, : even - 1]
    x_even = _cyclic_reduction(a_even, b_even, r_even)
    following = torch.cat([x_even[:, 1:], torch.zeros_like(x_even[:, :1])], dim=1)[:, :odd]
    x_odd = z - x_left @ x_even[:, :odd] - y_right @ following
    x = torch.stack([x_even[:, :odd], x_odd], dim=2).flatten(1, 2)
    return torch.cat([x, x_even[:, odd:]], dim=1)


def normal_equations(problem: Problem, states: torch.Tensor) -> _Banded:
    clips, frames = states.shape[:2]
    residuals, pairs, j_res, j_pair = _frame_jacobians(problem, states)
    w = problem.reweight(residuals)
    eq = _Banded(clips, frames, states)
    eq.add(0, [w[..., None] * j_res], w * residuals)
    if frames > 1 and pairs.shape[-1]:
        w = problem.pair_weight
        eq.add(0, [-w[..., None] * j_pair[:, :-1], w[..., None] * j_pair[:, 1:]], w * (pairs[:, 1:] - pairs[:, :-1]))
    if frames > 2:
        w = problem.accel_weight.sqrt()[..., None]  # (B, T-2, 1)
        s = tangent_map(states)
        accel = w * (states[:, 2:] - 2 * states[:, 1:-1] + states[:, :-2])
        eq.add(0, [w[..., None] * c * s[:, i : frames - 2 + i] for i, c in enumerate(STENCIL)], accel)
    return eq


def minimise(problem: Problem, states: torch.Tensor, iterations: int, tolerance: float) -> torch.Tensor:
    """At most ``iterations`` accepted Levenberg–Marquardt steps from ``states`` (B, T, 19), each clip its own:
    a clip stops when a step lowers its cost by less than ``tolerance`` of it, or when no damping finds a lower
    cost; the others go on."""
    clips = len(states)
    damping = states.new_full((clips,), 1e-3)
    active = torch.ones(clips, dtype=torch.bool, device=states.device)
    with torch.no_grad():
        cost = problem.cost(states)
        for _ in range(iterations):
            eq = normal_equations(problem, states)
            pending, taken, new_cost = active.clone(), states.clone(), cost.clone()
            while bool(pending.any()):
                candidate = retract(states, eq.solve(damping, problem.free))
                new = problem.cost(candidate)
                better = pending & (new < cost)
                taken[better], new_cost[better] = candidate[better], new[better]
                pending &= ~better
                damping = torch.where(pending, damping * 4.0, damping)
                stuck = pending & (damping > 1e8)  # no step lowers this clip's cost: it is where it stops
                active &= ~stuck
                pending &= ~stuck
            gain = cost - new_cost
            damping = torch.where(active, (damping / 3.0).clamp_min(1e-9), damping)
            states, cost = taken, new_cost
            active &= gain >= tolerance * cost
            if not bool(active.any()):
                break
    return states
