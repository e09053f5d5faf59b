"""Geometric gate: reprojection limits, unseen frames, implausible trajectories and landmarks that jump."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pipeline.gates.geometric import continuity_check, geometric_gate, trajectory_check
from pipeline.gates.thresholds import GateThresholds
from pipeline.generation.choreography import Choreographer
from pipeline.motion.resample import resample
from pipeline.prompts.proposal import parse_prompt
from pipeline.robot.kinematics import ForwardKinematics


def _standing(go2, frames: int = 48) -> np.ndarray:
    return np.repeat(go2.default_state()[None], frames, axis=0)


def _landmarks(go2, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The landmarks of ``states`` as the canonical camera sees them, every one confident."""
    fk = ForwardKinematics(go2, dtype=torch.float64)
    pixels = go2.canonical_camera.project_np(fk.landmarks(torch.tensor(states)).numpy())
    return pixels, np.ones(pixels.shape[:2])


def _gate(go2, reprojection_px: np.ndarray, **limits):
    states = _standing(go2, len(reprojection_px))
    return geometric_gate(reprojection_px, states, 24.0, *_landmarks(go2, states), **limits)


@pytest.fixture(scope="module")
def pounce(go2) -> np.ndarray:
    """A fast, sudden motion at the video's rate: what a jump check must not take for a cut."""
    motion = Choreographer(go2)(parse_prompt("pounces forward playfully energetically"), seed=3).motion
    return resample(motion, 24.0).states


def test_a_good_fit_passes_with_its_scores(go2):
    err = np.full(48, 3.0)
    err[10] = 12.0
    decision = _gate(go2, err)
    assert decision.passed and decision.scores["reprojection_max_px"] == 12.0
    assert abs(decision.scores["reprojection_mean_px"] - np.mean(err)) < 1e-12


def test_the_paper_limits_reject_a_poor_mean_or_one_bad_frame(go2):
    limits = GateThresholds()
    poor = _gate(go2, np.full(48, 21.0), mean_limit_px=limits.reprojection_mean_max_px)
    assert not poor.passed and "mean reprojection error 21.0 px ≥ 20 px" in poor.reason
    spike = np.full(48, 2.0)
    spike[30] = 140.0
    one_bad = _gate(go2, spike, frame_limit_px=limits.reprojection_frame_max_px)
    assert not one_bad.passed and "frame 30" in one_bad.reason


def test_frames_the_extraction_could_not_see_fail_the_clip(go2):
    err = np.full(48, 2.0)
    err[40:] = np.inf
    decision = _gate(go2, err)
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


def test_frames_dropped_from_a_moving_clip_are_a_jump_and_fast_smooth_motion_is_not(go2, pounce):
    keypoints, confidences = _landmarks(go2, pounce)
    smooth = continuity_check(keypoints, confidences)
    assert smooth.passed and smooth.scores["max_jump_ratio"] < 3.0, smooth.scores
    moving = int(np.argmax(np.linalg.norm(np.diff(keypoints, axis=0), axis=-1).mean(-1)))  # the fastest move
    cut = np.r_[: moving - 4, moving + 4 : len(pounce)]  # 8 frames (a third of a second) dropped there
    dropped = geometric_gate(np.full(len(cut), 1.0), pounce[cut], 24.0, keypoints[cut], confidences[cut])
    assert not dropped.passed and "frames dropped" in dropped.reason
    assert f"from frame {moving - 5} to {moving - 4}" in dropped.reason


def test_a_jump_counts_only_where_many_landmarks_make_it(go2, pounce):
    keypoints, confidences = _landmarks(go2, pounce)
    slips = keypoints.copy()
    slips[40, :2] += 30.0  # the detector slips on two landmarks for one frame
    assert continuity_check(slips, confidences).passed
    moving = int(np.argmax(np.linalg.norm(np.diff(keypoints, axis=0), axis=-1).mean(-1)))
    cut = np.r_[: moving - 4, moving + 4 : len(pounce)]
    assert not continuity_check(keypoints[cut], confidences[cut]).passed
    unseen = confidences[cut].copy()
    unseen[moving - 5 : moving - 3] = 0.0  # landmarks not seen beside the cut judge nothing there
    assert continuity_check(keypoints[cut], unseen).passed
