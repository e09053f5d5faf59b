"""The Motion type validates its data and names the frame that is wrong."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.motion import Motion, MotionError
from tests.pipeline.motion.helpers import standing


def test_views_and_duration(go2):
    motion = standing(go2, frames=51, fps=50)
    assert motion.num_frames == 51 and motion.duration == pytest.approx(1.0)
    assert motion.root_pos.shape == (51, 3) and motion.root_quat.shape == (51, 4) and motion.joint_pos.shape == (51, 12)
    with pytest.raises(ValueError):
        motion.states[0, 0] = 1.0  # read-only: a motion never changes under its holder


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda s: s[:, :18], r"\(T, 19\)"),
        (lambda s: s[:0], "no frames"),
        (lambda s: np.where(np.arange(len(s))[:, None] == 7, np.nan, s), "frame 7"),
        (lambda s: np.concatenate([s[:, :3], 2 * s[:, 3:7], s[:, 7:]], 1), "norm 2.0000"),
    ],
)
def test_malformed_states_fail_clearly(go2, mutate, message):
    states = standing(go2).states.copy()
    with pytest.raises(MotionError, match=message):
        Motion(mutate(states), 50.0, name="bad")


def test_fps_must_be_positive(go2):
    with pytest.raises(MotionError, match="fps"):
        Motion(standing(go2).states, 0.0)


def test_joint_limits_are_checked_with_a_tolerance(go2):
    states = standing(go2).states.copy()
    states[10, 7 + 2] = go2.joint_limits[2, 1] + 0.03  # calf just past its limit
    Motion(states, 50).check_joint_limits(go2.joint_limits, tolerance=0.05)
    states[10, 7 + 2] = go2.joint_limits[2, 1] + 0.2
    with pytest.raises(MotionError, match=r"joint 2 .* at frame 10"):
        Motion(states, 50, name="x").check_joint_limits(go2.joint_limits, tolerance=0.05)


def test_from_parts_normalises_rounded_quaternions_but_rejects_garbage(go2):
    s = standing(go2).states
    m = Motion.from_parts(s[:, :3], s[:, 3:7] * 1.01, s[:, 7:], 50)
    np.testing.assert_allclose(np.linalg.norm(m.root_quat, axis=1), 1.0)
    with pytest.raises(MotionError, match="frame 0"):
        Motion.from_parts(s[:, :3], s[:, 3:7] * 0, s[:, 7:], 50)
