"""Pinhole camera model matching MuJoCo's rendering (vertical fovy, square pixels).

Pixel coordinates are continuous: u grows to the right, v grows downward, and pixel (i, j) covers
[i, i+1) × [j, j+1), so its centre is (i + 0.5, j + 0.5). ``rotation`` is MuJoCo's ``cam_xmat``
(world from camera; camera x right, y up, looking along -z).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import mujoco
import numpy as np
import torch

from pipeline.robot.description import CameraSpec


@dataclass(frozen=True)
class Camera:
    width: int
    height: int
    fovy: float  # degrees, vertical field of view
    position: tuple[float, ...]  # (3,) world
    rotation: tuple[float, ...]  # (9,) row-major world-from-camera matrix

    @property
    def focal(self) -> float:
        """Focal length in pixels (same in x and y)."""
        return 0.5 * self.height / math.tan(math.radians(self.fovy) / 2)

    def scaled(self, scale: float) -> Camera:
        """The same view at ``scale`` of this resolution (even sizes, as video codecs want)."""
        if scale == 1.0:
            return self
        w, h = int(self.width * scale) // 2 * 2, int(self.height * scale) // 2 * 2
        return replace(self, width=w, height=h)

    def intrinsics(self) -> np.ndarray:
        """OpenCV-style K (camera looks along +z, y down)."""
        f = self.focal
        return np.array([[f, 0.0, self.width / 2], [0.0, f, self.height / 2], [0.0, 0.0, 1.0]])

    def extrinsics(self) -> np.ndarray:
        """OpenCV-style [R | t] (3, 4) taking world points into the camera frame."""
        r_wc = np.asarray(self.rotation).reshape(3, 3)
        flip = np.diag([1.0, -1.0, -1.0])  # MuJoCo/OpenGL camera axes → OpenCV axes
        r_cw = flip @ r_wc.T
        t = -r_cw @ np.asarray(self.position)
        return np.concatenate([r_cw, t[:, None]], axis=1)

    def to_camera(self, points: torch.Tensor) -> torch.Tensor:
        """World points (..., 3) → MuJoCo camera-frame points (..., 3)."""
        rot = torch.as_tensor(self.rotation, dtype=points.dtype, device=points.device).reshape(3, 3)
        pos = torch.as_tensor(self.position, dtype=points.dtype, device=points.device)
        return (points - pos) @ rot

    def project(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """World points (..., 3) → pixels (..., 2) and depth along the view axis (...,) in metres.

        Differentiable; points behind the camera get depth ≤ 0 and meaningless pixels.
        """
        local = self.to_camera(points)
        depth = -local[..., 2]
        safe = torch.where(depth.abs() < 1e-9, torch.full_like(depth, 1e-9), depth)
        f = self.focal
        u = self.width / 2 + f * local[..., 0] / safe
        v = self.height / 2 - f * local[..., 1] / safe
        return torch.stack([u, v], dim=-1), depth

    def project_np(self, points: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            pixels, _ = self.project(torch.as_tensor(np.asarray(points, dtype=np.float64)))
        return pixels.numpy()

    def inside(self, pixels: np.ndarray, margin_px: float = 0.0) -> np.ndarray:
        """Pixels (..., 2) → (...,) True where a pixel is in the image, at least ``margin_px`` from its edges."""
        size = np.array([self.width, self.height])
        return ((pixels >= margin_px) & (pixels < size - margin_px)).all(-1)

    # --- construction and metadata -----------------------------------------------------------
    @staticmethod
    def from_spec(spec: CameraSpec) -> Camera:
        pos = np.asarray(spec.position())
        return Camera(spec.width, spec.height, spec.fovy, tuple(pos), tuple(look_at(pos, spec.lookat).ravel()))

    @staticmethod
    def from_mujoco(model: mujoco.MjModel, data: mujoco.MjData, name: str, width: int, height: int) -> Camera:
        cam = model.camera(name)
        return Camera(
            width,
            height,
            float(model.cam_fovy[cam.id]),
            tuple(float(x) for x in data.cam_xpos[cam.id]),
            tuple(float(x) for x in data.cam_xmat[cam.id]),
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "width": self.width,
            "height": self.height,
            "fovy": self.fovy,
            "position": list(self.position),
            "rotation": list(self.rotation),
            "intrinsics": self.intrinsics().tolist(),
            "extrinsics": self.extrinsics().tolist(),
        }

    @staticmethod
    def from_dict(data: dict[str, Any]) -> Camera:
        rotation = np.asarray(data["rotation"], dtype=float).reshape(3, 3)
        if not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-5):
            raise ValueError("camera rotation is not orthonormal")
        return Camera(
            int(data["width"]),
            int(data["height"]),
            float(data["fovy"]),
            tuple(float(x) for x in data["position"]),
            tuple(float(x) for x in rotation.ravel()),
        )


def look_at(position: np.ndarray, target: tuple[float, float, float] | np.ndarray) -> np.ndarray:
    """World-from-camera rotation (MuJoCo axes) for a camera at `position` looking at `target`."""
    forward = np.asarray(target, dtype=float) - np.asarray(position, dtype=float)
    forward /= np.linalg.norm(forward)
    up = np.array([0.0, 0.0, 1.0])
    right = np.cross(forward, up)
    if np.linalg.norm(right) < 1e-9:  # looking straight down or up
        right = np.array([1.0, 0.0, 0.0])
    right /= np.linalg.norm(right)
    z = -forward
    y = np.cross(z, right)
    return np.stack([right, y, z], axis=1)
