"""Resampling (lerp + slerp) and finite-difference velocities, against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline import rotations as rot
from pipeline.motion import Motion
from pipeline.motion.resample import resample, sample_times
from pipeline.motion.velocity import joint_velocity, root_angular_velocity, root_linear_velocity
from tests.pipeline.motion.helpers import spinning


def test_24fps_to_50hz_keeps_linear_paths_and_constant_rotation_rates(go2):
    fps_in = 24.0
    t = np.arange(121) / fps_in  # 5 s
    states = np.tile(go2.default_state(), (len(t), 1))
    states[:, 0] = 0.3 * t  # walk forward at 0.3 m/s
    yaw = 0.8 * t  # turn at 0.8 rad/s
    states[:, 3:7] = np.stack([np.cos(yaw / 2), 0 * t, 0 * t, np.sin(yaw / 2)], 1)
    states[:, 7 + 1] = 0.9 + 0.1 * t
    out = resample(Motion(states, fps_in), 50.0)
    t50 = np.arange(out.num_frames) / 50.0
    assert out.fps == 50.0 and out.num_frames == 251 and out.duration == pytest.approx(5.0)
    np.testing.assert_allclose(out.root_pos[:, 0], 0.3 * t50, atol=1e-12)
    np.testing.assert_allclose(out.joint_pos[:, 1], 0.9 + 0.1 * t50, atol=1e-12)
    expected = np.stack([np.cos(0.4 * t50), 0 * t50, 0 * t50, np.sin(0.4 * t50)], 1)
    np.testing.assert_allclose(out.root_quat, expected, atol=1e-9)  # slerp is exact on one axis


def test_slerp_takes_the_short_arc_and_resampling_back_is_stable(go2):
    motion = spinning(go2, fps=24)
    flipped = motion.states.copy()
    flipped[1::2, 3:7] *= -1  # same rotations, opposite sign every other frame
    a = resample(Motion(flipped, 24), 50)
    b = resample(motion, 50)
    np.testing.assert_allclose(rot.np_apply(rot.angle_between, a.root_quat, b.root_quat), 0, atol=1e-6)
    back = resample(b, 24)
    np.testing.assert_allclose(back.root_pos, motion.root_pos, atol=1e-9)
    assert rot.np_apply(rot.angle_between, back.root_quat, motion.root_quat).max() < 1e-6


def test_sample_times_never_pass_the_clip_end():
    times = sample_times(1.0, 24.0)
    assert times[-1] <= 1.0 and len(times) == 25


def test_velocities_match_analytic_derivatives(go2):
    fps = 200.0
    t = np.arange(401) / fps
    states = np.tile(go2.default_state(), (len(t), 1))
    states[:, 1] = np.sin(t)
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    states[:, 3:7] = rot.np_apply(rot.from_axis_angle, np.tile(axis, (len(t), 1)), 1.5 * t)
    states[:, 7] = 0.2 * np.sin(3 * t)
    motion = Motion(states, fps)
    inner = slice(1, -1)
    np.testing.assert_allclose(root_linear_velocity(motion)[inner, 1], np.cos(t)[inner], atol=1e-4)
    np.testing.assert_allclose(joint_velocity(motion)[inner, 0], 0.6 * np.cos(3 * t)[inner], atol=1e-3)
    np.testing.assert_allclose(root_angular_velocity(motion), np.tile(1.5 * axis, (len(t), 1)), atol=1e-6)


def test_angular_velocity_is_in_the_world_frame(go2):
    """A body pitched 90° about y that then spins about world z has ω along world z."""
    fps = 100.0
    t = np.arange(101) / fps
    pitch90 = np.array([np.cos(np.pi / 4), 0, np.sin(np.pi / 4), 0])
    spin = rot.np_apply(rot.from_axis_angle, np.tile([0.0, 0.0, 1.0], (len(t), 1)), 2.0 * t)
    states = np.tile(go2.default_state(), (len(t), 1))
    states[:, 3:7] = rot.np_apply(rot.multiply, spin, np.tile(pitch90, (len(t), 1)))
    omega = root_angular_velocity(Motion(states, fps))
    np.testing.assert_allclose(omega, np.tile([0, 0, 2.0], (len(t), 1)), atol=1e-6)
