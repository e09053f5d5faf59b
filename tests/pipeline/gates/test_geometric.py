"""Geometric gate: reprojection limits, unseen frames and implausible trajectories."""

from __future__ import annotations

import numpy as np

from pipeline.gates.geometric import geometric_gate, trajectory_check
from pipeline.gates.thresholds import GateThresholds


def _standing(go2, frames: int = 48) -> np.ndarray:
    return np.repeat(go2.default_state()[None], frames, axis=0)


def test_a_good_fit_passes_with_its_scores(go2):
    err = np.full(48, 3.0)
    err[10] = 12.0
    decision = geometric_gate(err, _standing(go2), 24.0)
    assert decision.passed and decision.scores["reprojection_max_px"] == 12.0
    assert abs(decision.scores["reprojection_mean_px"] - np.mean(err)) < 1e-12


def test_the_paper_limits_reject_a_poor_mean_or_one_bad_frame(go2):
    limits = GateThresholds()
    poor = geometric_gate(np.full(48, 21.0), _standing(go2), 24.0, limits.reprojection_mean_max_px)
    assert not poor.passed and "mean reprojection error 21.0 px ≥ 20 px" in poor.reason
    spike = np.full(48, 2.0)
    spike[30] = 140.0
    one_bad = geometric_gate(spike, _standing(go2), 24.0, frame_limit_px=limits.reprojection_frame_max_px)
    assert not one_bad.passed and "frame 30" in one_bad.reason


def test_frames_the_extraction_could_not_see_fail_the_clip(go2):
    err = np.full(48, 2.0)
    err[40:] = np.inf
    decision = geometric_gate(err, _standing(go2), 24.0)
    assert not decision.passed and "not found in 8 frames" in decision.reason


def test_nan_and_exploding_trajectories_are_rejected(go2):
    states = _standing(go2)
    nan = states.copy()
    nan[5, 2] = np.nan
    assert "not finite" in trajectory_check(nan, 24.0).reason
    flying = states.copy()
    flying[20:, 2] += 3.0
    decision = trajectory_check(flying, 24.0)
    assert not decision.passed and "root height" in decision.reason and "m/s" in decision.reason
    whip = states.copy()
    whip[20, 8] += 2.5  # a thigh swings 2.5 rad in one 24 fps frame
    assert "joint moves" in trajectory_check(whip, 24.0).reason
    assert "(T, 19)" in trajectory_check(states[:, :7], 24.0).reason
    assert trajectory_check(states, 24.0).passed
