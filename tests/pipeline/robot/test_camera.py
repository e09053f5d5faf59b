"""The pinhole camera projects world points where MuJoCo renders them."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch

from pipeline.robot.camera import Camera
from pipeline.robot.kinematics import ForwardKinematics
from pipeline.robot.model import Robot
from pipeline.robot.scene import CANONICAL_CAMERA
from tests.conftest import random_states

MARKER_GROUP = 5


def _with_markers(robot: Robot) -> Robot:
    """A copy of the robot with a tiny sphere on every landmark, in a geom group of its own."""
    spec = robot.spec.copy()
    for lm in robot.description.landmarks:
        spec.body(lm.body).add_geom(
            name=f"marker_{lm.name}",
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[0.006, 0, 0],
            pos=list(lm.offset),
            group=MARKER_GROUP,
            contype=0,
            conaffinity=0,
        )
    return Robot(robot.description, spec)


def _rendered_centroids(robot: Robot, state: np.ndarray, camera: Camera) -> dict[str, np.ndarray]:
    data = robot.new_data(state)
    option = mujoco.MjvOption()
    option.geomgroup[:] = 0
    option.geomgroup[MARKER_GROUP] = 1  # markers only, so none hides behind the robot
    with mujoco.Renderer(robot.model, camera.height, camera.width) as renderer:
        renderer.enable_segmentation_rendering()
        renderer.update_scene(data, camera=CANONICAL_CAMERA, scene_option=option)
        seg = renderer.render()
    centroids = {}
    for lm in robot.description.landmarks:
        gid = robot.model.geom(f"marker_{lm.name}").id
        rows, cols = np.nonzero((seg[..., 0] == gid) & (seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)))
        if len(rows) >= 5:
            centroids[lm.name] = np.array([cols.mean() + 0.5, rows.mean() + 0.5])  # pixel centres
    return centroids


@pytest.mark.parametrize("which", ["go2", "menagerie_go2"])
def test_projected_landmarks_land_within_2px_of_rendered_markers(which, request):
    robot = _with_markers(request.getfixturevalue(which))
    camera = Camera.from_mujoco(
        robot.model, robot.new_data(), CANONICAL_CAMERA, robot.description.camera.width, robot.description.camera.height
    )
    fk = ForwardKinematics(robot, dtype=torch.float64)
    states = random_states(robot, 4, seed=5)
    states[:, :3] = robot.default_state()[:3] + np.array([0.05, -0.05, 0.05])  # keep the robot in view
    states = np.vstack([robot.default_state(), states])
    errors = []
    for state in states:
        pixels = camera.project_np(fk.landmarks(torch.as_tensor(state)).numpy())
        rendered = _rendered_centroids(robot, state, camera)
        assert len(rendered) >= len(robot.description.landmarks) - 2
        for name, centroid in rendered.items():
            errors.append(np.linalg.norm(pixels[robot.description.landmark_names.index(name)] - centroid))
    assert max(errors) < 2.0, f"max error {max(errors):.2f} px"


def test_camera_from_spec_matches_the_compiled_scene_camera(go2):
    ours = go2.canonical_camera
    compiled = Camera.from_mujoco(go2.model, go2.new_data(), CANONICAL_CAMERA, ours.width, ours.height)
    np.testing.assert_allclose(ours.position, compiled.position, atol=1e-6)
    np.testing.assert_allclose(ours.rotation, compiled.rotation, atol=1e-6)
    assert ours.fovy == pytest.approx(compiled.fovy)


def test_opencv_intrinsics_and_extrinsics_agree_with_project(go2):
    camera = go2.canonical_camera
    points = np.random.default_rng(0).normal(scale=0.3, size=(50, 3)) + np.array([0, 0, 0.25])
    rt = camera.extrinsics()
    cam = points @ rt[:, :3].T + rt[:, 3]
    uvw = cam @ camera.intrinsics().T
    np.testing.assert_allclose(uvw[:, :2] / uvw[:, 2:], camera.project_np(points), atol=1e-9)


def test_camera_metadata_round_trips_and_rejects_bad_rotation(go2):
    camera = go2.canonical_camera
    assert Camera.from_dict(camera.to_dict()) == camera
    bad = camera.to_dict() | {"rotation": [1, 0, 0, 0, 2, 0, 0, 0, 1]}
    with pytest.raises(ValueError, match="orthonormal"):
        Camera.from_dict(bad)


def test_a_pixel_is_inside_the_image_only_away_from_its_edges_by_the_margin(go2):
    camera = go2.canonical_camera
    w, h = camera.width, camera.height
    pixels = np.array([[0.0, 0.0], [w - 0.5, h - 0.5], [w, 10.0], [-1.0, 10.0], [20.0, 20.0], [w - 20.0, 10.0]])
    np.testing.assert_array_equal(camera.inside(pixels), [True, True, False, False, True, True])
    np.testing.assert_array_equal(camera.inside(pixels, margin_px=15.0), [False, False, False, False, True, False])
