"""Offscreen MuJoCo rendering of robot states from a pinhole camera (EGL, else OSMesa).

Shadows are off (≈10× faster offscreen, and the cameras are fixed). A camera other than the robot's
canonical one is added to a copy of the scene, so every view renders exactly as its Camera says.
"""

from __future__ import annotations

from collections.abc import Iterator

import mujoco
import numpy as np

from pipeline.robot.camera import Camera
from pipeline.robot.model import Robot
from pipeline.robot.scene import CANONICAL_CAMERA, add_camera


def _check_offscreen_backend() -> None:
    from mujoco.rendering.classic import gl_context

    backend = getattr(gl_context, "_MUJOCO_GL", "x")
    if not backend:
        raise RuntimeError(
            "mujoco was imported before MUJOCO_GL was set, so it has no offscreen OpenGL: import pipeline "
            "first or run with MUJOCO_GL=egl (or osmesa)"
        )
    if backend in ("disable", "disabled", "off", "false", "0"):
        raise RuntimeError(
            f"MUJOCO_GL={backend}: no offscreen OpenGL to render with; install libegl1 (or libosmesa6), "
            "or set MUJOCO_GL=egl (or osmesa)"
        )


class SceneRenderer:
    """Renders states of one robot from one camera; reuse it for many frames."""

    def __init__(self, robot: Robot, camera: Camera | None = None, antialias: bool = False, private: bool = False):
        """`antialias` renders with 4× multisampling: smoother edges, about twice the time; `private` gives the
        renderer its own copy of the model, for changes to its look that must not reach the robot's."""
        _check_offscreen_backend()
        self.robot = robot
        self.camera = camera or robot.canonical_camera
        canonical = camera is None or camera == robot.canonical_camera
        if canonical and not antialias and not private:
            self.model, self.camera_name = robot.model, CANONICAL_CAMERA
        else:
            spec = robot.spec.copy()
            if antialias:
                spec.visual.quality.offsamples = 4
            self.camera_name = CANONICAL_CAMERA
            if not canonical:
                add_camera(spec, self.camera, name="view")
                self.camera_name = "view"
            self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self._renderer = mujoco.Renderer(self.model, self.camera.height, self.camera.width)
        self._option = mujoco.MjvOption()
        self._option.geomgroup[3] = 0  # collision primitives stay invisible

    def render(self, state: np.ndarray) -> np.ndarray:
        """One RGB frame (H, W, 3) uint8 of a 19-D state."""
        self._update(state)
        return self._renderer.render()

    def segment(self, state: np.ndarray) -> np.ndarray:
        """(H, W, 2) int32: object id and object type of each pixel (-1 where nothing is hit)."""
        self._update(state)
        self._renderer.enable_segmentation_rendering()
        try:
            return self._renderer.render()
        finally:
            self._renderer.disable_segmentation_rendering()

    def set_camera(self, camera: Camera) -> None:
        """Move this renderer's own camera (same resolution), without rebuilding the scene."""
        if self.camera_name == CANONICAL_CAMERA or (camera.width, camera.height) != (
            self.camera.width,
            self.camera.height,
        ):
            raise ValueError("only a renderer made with its own camera of the same resolution can move it")
        cam = self.model.camera(self.camera_name).id
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.asarray(camera.rotation, dtype=np.float64))
        self.model.cam_pos[cam], self.model.cam_quat[cam], self.model.cam_fovy[cam] = camera.position, quat, camera.fovy
        self.camera = camera

    def _update(self, state: np.ndarray) -> None:
        self.data.qpos[:] = self.robot.state_to_qpos(state)
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)
        self._renderer.update_scene(self.data, camera=self.camera_name, scene_option=self._option)
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0

    def background(self) -> np.ndarray:
        """The scene without the robot (its geoms made transparent for one frame): a background plate."""
        robot_geoms = np.isin(self.model.geom_bodyid, self.robot.body_ids)
        alpha = self.model.geom_rgba[robot_geoms, 3].copy()
        mat_alpha = self.model.mat_rgba[:, 3].copy()
        self.model.geom_rgba[robot_geoms, 3] = 0.0
        used = self.model.geom_matid[robot_geoms]
        self.model.mat_rgba[used[used >= 0], 3] = 0.0
        try:
            return self.render(self.robot.default_state())
        finally:
            self.model.geom_rgba[robot_geoms, 3] = alpha
            self.model.mat_rgba[:, 3] = mat_alpha

    def frames(self, states: np.ndarray) -> Iterator[np.ndarray]:
        for state in states:
            yield self.render(state)

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self) -> SceneRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
