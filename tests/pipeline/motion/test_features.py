"""Kinematic diversity features on motions whose answers are known."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.motion import Motion
from pipeline.motion.features import motion_features, summarize
from tests.pipeline.motion.helpers import pitching, spinning, standing


def test_standing_still_is_static_and_flat(go2):
    f = motion_features(standing(go2, frames=100))
    assert f.static_ratio == 1.0
    assert f.yaw_total == pytest.approx(0) and f.pitch_range == pytest.approx(0)
    assert f.root_z_range == pytest.approx(0) and f.joint_std == pytest.approx(0) and f.fr_diff == pytest.approx(0)
    assert f.duration == pytest.approx(99 / 50)


def test_one_full_turn_is_360_degrees_of_yaw(go2):
    f = motion_features(spinning(go2, turns=1.0, seconds=4.0))
    assert f.yaw_total == pytest.approx(360.0, abs=0.5)
    assert f.static_ratio == 0.0


def test_pitch_and_height_ranges(go2):
    f = motion_features(pitching(go2, amplitude=0.3))
    assert f.pitch_range == pytest.approx(np.degrees(0.6), abs=0.5)
    assert f.root_z_range == pytest.approx(0.1, abs=1e-3)


def test_front_rear_asymmetry_and_joint_std(go2):
    states = standing(go2, frames=100).states.copy()
    states[:, 7 + 1] += 0.5  # FL thigh forward
    states[:, 7 + 4] += 0.5  # FR thigh forward: front legs differ from rear by 0.5 rad in the thigh
    f = motion_features(Motion(states, 50))
    assert f.fr_diff == pytest.approx(np.degrees(0.5) / 3, abs=1e-6)  # mean over hip, thigh, calf
    states[:, 7] = np.linspace(-0.5, 0.5, 100)
    f = motion_features(Motion(states, 50))
    assert f.joint_std == pytest.approx(np.degrees(np.linspace(-0.5, 0.5, 100).std()) / 12, rel=1e-6)


def test_summary_over_a_dataset(go2):
    features = [motion_features(m) for m in (standing(go2), spinning(go2), pitching(go2))]
    s = summarize(features)
    assert s.count == 3
    assert s.total_duration == pytest.approx(sum(f.duration for f in features))
    assert s.max["yaw_total"] == pytest.approx(features[1].yaw_total)
    assert s.min["static_ratio"] == 0.0
    assert summarize([]).count == 0
