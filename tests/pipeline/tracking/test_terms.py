"""Reward, termination and observation terms against hand-computed cases."""

from __future__ import annotations

import math

import torch

from pipeline import rotations as rot
from pipeline.robot.description import TerminationLimits
from pipeline.tracking import terms


def _bodies(n: int = 2, b: int = 3) -> terms.Bodies:
    g = torch.Generator().manual_seed(0)
    pos = torch.randn(n, b, 3, generator=g)
    pos[:, :, 2] = pos[:, :, 2].abs() + 0.2
    quat = rot.normalize(torch.randn(n, b, 4, generator=g))
    return terms.Bodies(pos, quat, torch.randn(n, b, 3, generator=g), torch.randn(n, b, 3, generator=g))


def _yaw(angle: float) -> torch.Tensor:
    return torch.tensor([math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2)])


def test_a_perfect_track_has_zero_error_and_full_reward():
    ref = _bodies()
    errors = terms.tracking_errors(ref, ref, anchor=0)
    for name, err in errors.items():
        assert torch.allclose(err, torch.zeros_like(err), atol=1e-5), name
    assert torch.allclose(terms.kernel(errors["body_pos"], 0.3), torch.ones(2))


def test_anchor_position_error_is_the_squared_distance():
    ref = _bodies()
    robot = terms.Bodies(ref.pos.clone(), ref.quat, ref.lin_vel, ref.ang_vel)
    robot.pos[:, 0, 0] += 0.3  # the anchor 0.3 m off
    err = terms.tracking_errors(robot, ref, anchor=0)["anchor_pos"]
    assert torch.allclose(err, torch.full((2,), 0.09), atol=1e-6)
    assert torch.allclose(terms.kernel(err, 0.3), torch.full((2,), math.exp(-1)), atol=1e-6)


def test_relative_body_targets_ignore_where_the_robot_stands_and_faces():
    ref = _bodies()
    turn = _yaw(0.7).expand(2, 3, 4)
    shift = torch.tensor([1.5, -2.0, 0.0])
    moved = terms.Bodies(rot.rotate(turn, ref.pos) + shift, rot.multiply(turn, ref.quat), ref.lin_vel, ref.ang_vel)
    errors = terms.tracking_errors(moved, ref, anchor=0)
    assert errors["body_pos"].max() < 1e-8 and errors["body_ori"].max() < 1e-8
    assert errors["anchor_pos"].min() > 1.0  # but the global anchor term sees the displacement


def test_orientation_error_is_the_squared_angle():
    ref = _bodies()
    tilt = torch.tensor([math.cos(0.2), math.sin(0.2), 0.0, 0.0])  # 0.4 rad about x
    robot = terms.Bodies(ref.pos, rot.multiply(ref.quat, tilt.expand(2, 3, 4)), ref.lin_vel, ref.ang_vel)
    errors = terms.tracking_errors(robot, ref, anchor=0)
    assert torch.allclose(errors["anchor_ori"], torch.full((2,), 0.16), atol=1e-5)


def test_pitch_rate_and_upward_velocity_errors():
    ref = _bodies()
    ref.quat[:] = torch.tensor([1.0, 0, 0, 0])
    robot = terms.Bodies(ref.pos, ref.quat, ref.lin_vel.clone(), ref.ang_vel.clone())
    robot.lin_vel[:, 0, 2] += 0.5
    robot.ang_vel[:, 0, 1] -= 2.0
    errors = terms.tracking_errors(robot, ref, anchor=0)
    assert torch.allclose(errors["anchor_up_vel"], torch.full((2,), 0.25), atol=1e-6)
    assert torch.allclose(errors["anchor_pitch_rate"], torch.full((2,), 4.0), atol=1e-5)


def test_joint_limit_violation_beyond_the_soft_range():
    limits = torch.tensor([[-1.0, 1.0], [0.0, 2.0]])
    q = torch.tensor([[0.95, 1.0], [-1.0, 2.1]])
    v = terms.joint_limit_violation(q, limits, soft=0.9)  # soft ranges [-0.9, 0.9] and [0.1, 1.9]
    assert torch.allclose(v, torch.tensor([0.05, 0.1 + 0.2]), atol=1e-6)


def test_terminations_by_reason():
    ref = _bodies(n=4)
    ref.quat[:] = torch.tensor([1.0, 0, 0, 0])
    robot = terms.Bodies(ref.pos.clone(), ref.quat.clone(), ref.lin_vel, ref.ang_vel)
    robot.pos[1, 0, 2] -= 0.3  # anchor sinks 0.3 m (> 0.25)
    robot.quat[2, 0] = torch.tensor([math.cos(0.5), math.sin(0.5), 0, 0])  # rolled 1 rad: gravity z 0.54 off
    feet_ref = torch.zeros(4, 2, 3)
    feet = feet_ref.clone()
    feet[3, 1, 2] = 0.3  # a foot lifted 0.3 m
    end = torch.tensor([2])
    limits = TerminationLimits(anchor_height_m=0.25, gravity=0.8, end_effector_height_m=0.25, anchor_position_m=0.5)
    reasons = terms.terminations(robot, ref, 0, feet, feet_ref, end, limits)
    assert reasons["anchor_height"].tolist() == [False, True, False, False]
    assert reasons["anchor_position"].tolist() == [False, False, False, False]  # 0.3 m < 0.5 m
    assert reasons["orientation"].tolist() == [False, False, False, False]  # 1 - cos(1) = 0.46 < 0.8
    assert reasons["end_effector"].tolist() == [False, False, False, True]
    robot.quat[2, 0] = torch.tensor([math.cos(1.0), math.sin(1.0), 0, 0])  # rolled 2 rad: 1.42 off
    assert terms.terminations(robot, ref, 0, feet, feet_ref, end, limits)["orientation"][2]
    robot.pos[0, 0, :2] += 0.6  # the root 0.6 m away from the reference's: lost
    assert terms.terminations(robot, ref, 0, feet, feet_ref, end, limits)["anchor_position"].tolist()[0]


def test_anchor_observation_is_identity_on_the_reference():
    ref = _bodies()
    pos, ori = terms.anchor_in_robot_frame(ref, ref, anchor=0)
    assert torch.allclose(pos, torch.zeros(2, 3), atol=1e-6)
    assert torch.allclose(ori, torch.tensor([1.0, 0, 0, 1, 0, 0]).expand(2, 6), atol=1e-6)
    body_pos, body_ori = terms.bodies_in_anchor_frame(ref, anchor=0)
    assert body_pos.shape == (2, 9) and body_ori.shape == (2, 18)
    assert torch.allclose(body_pos[:, :3], torch.zeros(2, 3), atol=1e-6)
