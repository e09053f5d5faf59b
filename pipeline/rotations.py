"""Quaternion and rotation helpers in torch, batched over leading dimensions.

Quaternions are **w x y z** (scalar first), as MuJoCo and the rest of the pipeline use. Every
function is differentiable and works for float32 and float64 on any device. NumPy callers go through
:func:`np_apply`, so there is one implementation of each formula.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

Tensor = torch.Tensor

_EPS = 1e-12


def normalize(q: Tensor) -> Tensor:
    return q / q.norm(dim=-1, keepdim=True).clamp_min(_EPS)


def conjugate(q: Tensor) -> Tensor:
    return torch.cat([q[..., :1], -q[..., 1:]], dim=-1)


def multiply(a: Tensor, b: Tensor) -> Tensor:
    """Hamilton product a ⊗ b (apply b first, then a)."""
    # In vector form (w, v): ten tensor ops instead of thirty component-wise ones, which matters where a
    # GPU step is ~1,000 tiny kernels.
    a, b = torch.broadcast_tensors(a, b)  # views; cross needs equal ranks
    aw, av, bw, bv = a[..., :1], a[..., 1:], b[..., :1], b[..., 1:]
    w = aw * bw - (av * bv).sum(dim=-1, keepdim=True)
    v = aw * bv + bw * av + torch.linalg.cross(av, bv, dim=-1)
    return torch.cat([w, v], dim=-1)


def rotate(q: Tensor, v: Tensor) -> Tensor:
    """Rotate vectors v (..., 3) by unit quaternions q (..., 4)."""
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * torch.linalg.cross(u, v, dim=-1)
    return v + w * t + torch.linalg.cross(u, t, dim=-1)


def rotate_inverse(q: Tensor, v: Tensor) -> Tensor:
    return rotate(conjugate(q), v)


def from_axis_angle(axis: Tensor, angle: Tensor) -> Tensor:
    """Quaternion for a rotation of `angle` (...,) about unit `axis` (..., 3)."""
    half = 0.5 * angle.unsqueeze(-1)
    return torch.cat([torch.cos(half), axis * torch.sin(half)], dim=-1)


def to_matrix(q: Tensor) -> Tensor:
    w, x, y, z = normalize(q).unbind(-1)
    return torch.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - w * z),
            2 * (x * z + w * y),
            2 * (x * y + w * z),
            1 - 2 * (x * x + z * z),
            2 * (y * z - w * x),
            2 * (x * z - w * y),
            2 * (y * z + w * x),
            1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    ).reshape(*q.shape[:-1], 3, 3)


def from_matrix(m: Tensor) -> Tensor:
    """Rotation matrices (..., 3, 3) to unit quaternions with w ≥ 0 (Shepperd's method)."""
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    trace = m00 + m11 + m22
    candidates = torch.stack(
        [
            torch.stack(
                [1 + trace, m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1
            ),
            torch.stack(
                [
                    m[..., 2, 1] - m[..., 1, 2],
                    1 + m00 - m11 - m22,
                    m[..., 0, 1] + m[..., 1, 0],
                    m[..., 0, 2] + m[..., 2, 0],
                ],
                -1,
            ),
            torch.stack(
                [
                    m[..., 0, 2] - m[..., 2, 0],
                    m[..., 0, 1] + m[..., 1, 0],
                    1 - m00 + m11 - m22,
                    m[..., 1, 2] + m[..., 2, 1],
                ],
                -1,
            ),
            torch.stack(
                [
                    m[..., 1, 0] - m[..., 0, 1],
                    m[..., 0, 2] + m[..., 2, 0],
                    m[..., 1, 2] + m[..., 2, 1],
                    1 - m00 - m11 + m22,
                ],
                -1,
            ),
        ],
        dim=-2,
    )
    diag = torch.stack([trace, m00, m11, m22], dim=-1)
    best = diag.argmax(dim=-1)
    q = torch.gather(candidates, -2, best[..., None, None].expand(*best.shape, 1, 4)).squeeze(-2)
    q = normalize(q)
    return canonical(q)


def canonical(q: Tensor) -> Tensor:
    """The representative of ±q with w ≥ 0."""
    return torch.where(q[..., :1] < 0, -q, q)


def log(q: Tensor) -> Tensor:
    """Rotation vector (axis · angle, angle in [0, π]) of unit quaternions."""
    q = canonical(normalize(q))
    v = q[..., 1:]
    s = v.norm(dim=-1, keepdim=True)
    angle = 2.0 * torch.atan2(s, q[..., :1])
    # angle/s → 2 as s → 0; the series keeps the gradient finite at the identity.
    scale = torch.where(s > 1e-6, angle / s.clamp_min(1e-12), 2.0 + s * s / 3.0)
    return v * scale


def exp(rotvec: Tensor) -> Tensor:
    angle = rotvec.norm(dim=-1, keepdim=True)
    half = 0.5 * angle
    scale = torch.where(angle > 1e-6, torch.sin(half) / angle.clamp_min(1e-12), 0.5 - angle * angle / 48.0)
    return torch.cat([torch.cos(half), rotvec * scale], dim=-1)


def angle_between(a: Tensor, b: Tensor) -> Tensor:
    """Geodesic angle (rad) between orientations a and b."""
    return log(multiply(conjugate(a), b)).norm(dim=-1)


def slerp(a: Tensor, b: Tensor, t: Tensor) -> Tensor:
    """Spherical interpolation between unit quaternions along the short arc; t (...,) in [0, 1]."""
    dot = (a * b).sum(-1, keepdim=True)
    b = torch.where(dot < 0, -b, b)
    delta = log(multiply(conjugate(a), b))
    return normalize(multiply(a, exp(delta * t.unsqueeze(-1))))


def body_x_axis(q: Tensor) -> Tensor:
    """The body x axis in the world, (..., 3): the first column of the rotation matrix, in closed form
    (no constant tensor to copy to the device, which would synchronise a GPU loop)."""
    w, x, y, z = q.unbind(-1)
    return torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)], dim=-1)


def yaw(q: Tensor) -> Tensor:
    """Heading angle (rad) of the body x axis projected on the ground plane."""
    forward = body_x_axis(q)
    return torch.atan2(forward[..., 1], forward[..., 0])


def pitch(q: Tensor) -> Tensor:
    """Nose-down positive pitch (rad) of the body x axis relative to the ground plane."""
    forward = body_x_axis(q)
    return torch.asin((-forward[..., 2]).clamp(-1.0, 1.0))


def xyzw_to_wxyz(q: Tensor) -> Tensor:
    return torch.cat([q[..., 3:], q[..., :3]], dim=-1)


def wxyz_to_xyzw(q: Tensor) -> Tensor:
    return torch.cat([q[..., 1:], q[..., :1]], dim=-1)


def np_apply(fn: Callable[..., Tensor], *arrays: np.ndarray | float) -> np.ndarray:
    """Run a torch function of this module on NumPy arrays (float64) and return NumPy."""
    tensors = [torch.from_numpy(np.array(a, dtype=np.float64)) for a in arrays]
    with torch.no_grad():
        return fn(*tensors).numpy()
