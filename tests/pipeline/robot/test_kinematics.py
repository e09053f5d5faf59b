"""Forward kinematics in torch equals MuJoCo's own, for the built-in and the Menagerie Go2."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pipeline import rotations as rot
from pipeline.robot.kinematics import ForwardKinematics, mujoco_body_poses
from pipeline.robot.model import load_robot
from tests.conftest import MENAGERIE_GO2, random_states

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


def _quat_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.minimum(np.abs(a - b).max(-1), np.abs(a + b).max(-1))


@pytest.mark.parametrize("which", ["go2", "menagerie_go2"])
@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("device", DEVICES)
def test_body_poses_match_mujoco_on_1000_random_configurations(which, dtype, device, request):
    robot = request.getfixturevalue(which)
    states = random_states(robot, 1000, seed=1)
    ref_pos, ref_quat = mujoco_body_poses(robot, states)
    fk = ForwardKinematics(robot, dtype=dtype, device=device)
    poses = fk(torch.as_tensor(states, device=device))
    pos, quat = poses.pos.cpu().double().numpy(), poses.quat.cpu().double().numpy()
    tol = 1e-5 if dtype == torch.float64 else 2e-5  # float32 rounding of ~1 m coordinates
    assert np.abs(pos - ref_pos).max() < tol
    assert _quat_distance(quat, ref_quat).max() < 1e-4


def test_bodies_with_two_joints_none_or_a_hinge_off_their_origin_match_mujoco(tmp_path):
    """The batched tree is general: the FL knee moved into the thigh's body (two hinges there, none in the calf),
    and the FR hip turning about a point off its body's origin."""
    xml = (MENAGERIE_GO2.parent / "go2.xml").read_text()
    xml = xml.replace('meshdir="assets"', f'meshdir="{MENAGERIE_GO2.parent / "assets"}"')
    knee = '<joint name="FL_calf_joint" class="knee"/>'
    thigh = '<joint name="FL_thigh_joint" class="front_hip"/>'
    assert knee in xml and thigh in xml
    xml = xml.replace(knee, "").replace(thigh, thigh + '<joint name="FL_calf_joint" class="knee" pos="0 0 -0.1"/>')
    hip = 'name="FR_thigh_joint" class="front_hip"'
    xml = xml.replace(hip, hip + ' pos="0.01 0 -0.05"')
    path = tmp_path / "go2.xml"
    path.write_text(xml)
    robot = load_robot("go2", model_path=path)
    states = random_states(robot, 200, seed=5)
    ref_pos, ref_quat = mujoco_body_poses(robot, states)
    poses = ForwardKinematics(robot, dtype=torch.float64)(torch.as_tensor(states))
    assert np.abs(poses.pos.numpy() - ref_pos).max() < 1e-9
    assert _quat_distance(poses.quat.numpy(), ref_quat).max() < 1e-9
    bent = states.copy()
    bent[:, 7 + robot.description.joints.index("FL_calf_joint")] += 0.5
    moved = mujoco_body_poses(robot, bent)[0] - ref_pos
    assert np.linalg.norm(moved[:, robot.body_names.index("FL_thigh")], axis=-1).min() > 0.01  # turns off its origin


def test_builtin_and_menagerie_bodies_agree_within_1mm(go2, menagerie_go2):
    assert go2.body_names == menagerie_go2.body_names
    states = random_states(go2, 1000, seed=2)
    ours = ForwardKinematics(go2, dtype=torch.float64)(torch.as_tensor(states)).pos
    theirs = ForwardKinematics(menagerie_go2, dtype=torch.float64)(torch.as_tensor(states)).pos
    assert (ours - theirs).abs().max().item() < 1e-3
    np.testing.assert_allclose(go2.joint_limits, menagerie_go2.joint_limits, atol=1e-4)


def test_landmarks_and_feet_are_body_points(go2):
    fk = ForwardKinematics(go2, dtype=torch.float64)
    state = torch.as_tensor(go2.default_state())
    feet = fk.feet(state)
    assert feet.shape == (4, 3)
    # The default pose stands where the simulated robot does: the foot spheres pressed ~1.3 cm into their soft
    # contact with the floor (tests/pipeline/tracking/test_env.py measures it), centres still above the floor.
    np.testing.assert_allclose(feet[:, 2].numpy(), go2.description.foot_radius - 0.0134, atol=0.001)
    assert (feet[:2, 0] > 0).all() and (feet[2:, 0] < 0).all()  # FL, FR in front; RL, RR behind
    assert (feet[[0, 2], 1] > 0).all() and (feet[[1, 3], 1] < 0).all()  # left legs at +y
    landmarks = fk.landmarks(state)
    assert landmarks.shape == (len(go2.description.landmarks), 3)
    names = go2.description.landmark_names
    assert torch.allclose(landmarks[names.index("FL_foot")], feet[0])
    assert landmarks[names.index("head")][0] > landmarks[names.index("base_back")][0]  # head is in front


def test_kinematics_is_differentiable(go2):
    fk = ForwardKinematics(go2, dtype=torch.float64)
    state = torch.tensor(random_states(go2, 3, seed=3), requires_grad=True)
    assert torch.autograd.gradcheck(lambda s: fk.landmarks(s), (state,), eps=1e-6, atol=1e-5)


def test_root_pose_moves_every_body_rigidly(go2):
    fk = ForwardKinematics(go2, dtype=torch.float64)
    state = torch.as_tensor(go2.default_state())
    moved = state.clone()
    z = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)
    turn = rot.from_axis_angle(z, torch.tensor(0.7, dtype=torch.float64))
    moved[:3] += torch.tensor([1.0, -2.0, 0.5], dtype=torch.float64)
    moved[3:7] = rot.multiply(turn, state[3:7])
    a, b = fk(state).pos, fk(moved).pos
    expected = rot.rotate(turn.expand(len(a), 4), a - state[:3]) + moved[:3]
    assert torch.allclose(b, expected, atol=1e-12)
