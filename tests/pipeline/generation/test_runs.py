"""Runs: trotting or pacing across the floor at a dog's speeds, which no filmed behaviour reaches, each a reference
the tracking gate would accept as feasible."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.generation.choreography import Choreographer
from pipeline.generation.choreography.runs import RunSettings, run
from pipeline.generation.choreography.solver import SPEED_SHARE
from pipeline.motion.velocity import joint_velocity
from pipeline.prompts.proposal import parse_prompt
from pipeline.tracking.feasibility import check_reference


@pytest.fixture(scope="module")
def choreographer(go2):
    return Choreographer(go2)


@pytest.fixture(scope="module")
def runs(choreographer):
    return [run(choreographer, np.random.default_rng(seed), RunSettings()) for seed in range(4)]


def _speed(motion) -> np.ndarray:
    return np.linalg.norm(np.diff(motion.states[:, :2], axis=0), axis=1) * motion.fps


def test_a_run_travels_faster_than_any_filmed_walk(choreographer, runs):
    walk = choreographer(parse_prompt("walk forward a few steps quickly and energetically"), seed=0).motion
    assert _speed(walk).max() < 0.5  # the camera's stage keeps the vocabulary's walks slow
    for r in runs:
        assert r.motion.meta["run"]["pattern"] in ("trot", "pace")
        assert 0.5 <= _speed(r.motion).max() <= 2.0 + 1e-6
        assert _speed(r.motion).sum() / r.motion.fps > 1.5  # metres run (a turning run may end where it began)


def test_a_run_is_a_feasible_reference_that_starts_and_ends_standing(go2, runs):
    allowed = SPEED_SHARE * np.asarray(go2.description.motors.velocity_limits)
    for r in runs:
        np.testing.assert_allclose(r.motion.states[0, 7:], go2.default_state()[7:], atol=1e-6)
        assert _speed(r.motion)[:5].max() < 0.05 and _speed(r.motion)[-5:].max() < 0.05
        assert (np.abs(joint_velocity(r.motion)) <= allowed + 1e-9).all()
        decision = check_reference(go2, r.motion)  # planted feet do not slide, nothing flies or passes the floor
        assert decision.passed, decision.reason


def test_a_run_too_fast_for_the_motors_is_run_slower(choreographer):
    fast = run(choreographer, np.random.default_rng(0), RunSettings(speed_m_s=(6.0, 6.0), turn_rad_s=(0.0, 0.0)))
    assert fast.motion.meta["run"]["speed_m_s"] < 6.0 * 0.8


def test_run_settings_refuse_an_empty_range():
    with pytest.raises(ValueError, match="low ≤ high"):
        RunSettings(speed_m_s=(2.0, 1.0))
