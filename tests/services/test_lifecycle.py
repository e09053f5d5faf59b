"""The lifecycle state machine: only legal moves, in lifecycle order."""

from __future__ import annotations

import pytest

from services.lifecycle import (
    STAGES,
    IllegalTransition,
    MotionState,
    RunState,
    check_motion_transition,
    check_run_transition,
    entry_state,
    next_state,
    validate_pipeline,
)

FULL = STAGES


def test_the_full_pipeline_walks_every_stage_then_accepts():
    state = MotionState.PENDING
    seen = []
    while state != MotionState.ACCEPTED:
        nxt = next_state(FULL, state)
        check_motion_transition(FULL, state, nxt)
        seen.append(nxt)
        state = nxt
    assert seen == [*STAGES, MotionState.ACCEPTED]


@pytest.mark.parametrize(
    ("current", "target"),
    [
        (MotionState.PENDING, MotionState.SCREENING),  # skipping a stage
        (MotionState.TRACKING, MotionState.GENERATING),  # going back
        (MotionState.PENDING, MotionState.ACCEPTED),
        (MotionState.ACCEPTED, MotionState.CANCELLED),  # terminal states are final
        (MotionState.REJECTED, MotionState.GENERATING),
        (MotionState.PENDING, MotionState.REJECTED),  # nothing judged it yet
    ],
)
def test_illegal_motion_moves_are_refused(current, target):
    with pytest.raises(IllegalTransition):
        check_motion_transition(FULL, current, target)


def test_a_motion_that_brought_its_video_enters_after_generation():
    check_motion_transition(FULL, MotionState.PENDING, MotionState.SCREENING, imported=True)
    for target in (MotionState.GENERATING, MotionState.EXTRACTING):
        with pytest.raises(IllegalTransition):
            check_motion_transition(FULL, MotionState.PENDING, target, imported=True)
    assert entry_state(FULL, imported=True) == MotionState.SCREENING and entry_state(FULL, False) == FULL[0]
    no_generation = [s for s in FULL if s != MotionState.GENERATING]
    assert entry_state(no_generation, imported=True) == no_generation[0]
    assert entry_state([MotionState.GENERATING], imported=True) == MotionState.ACCEPTED  # nothing left to do


def test_any_active_stage_may_end_rejected_failed_or_cancelled():
    for stage in STAGES:
        for end in (MotionState.REJECTED, MotionState.FAILED, MotionState.CANCELLED):
            check_motion_transition(FULL, stage, end)
    check_motion_transition(FULL, MotionState.PENDING, MotionState.CANCELLED)


def test_pipelines_are_ordered_subsequences():
    assert validate_pipeline(["generating", "extracting", "tracking"])[-1] == MotionState.TRACKING
    with pytest.raises(ValueError, match="order"):
        validate_pipeline(["tracking", "generating"])
    with pytest.raises(ValueError):
        validate_pipeline(["accepted"])
    with pytest.raises(ValueError):
        validate_pipeline([])


def test_stage_run_moves():
    check_run_transition(RunState.QUEUED, RunState.RUNNING)
    check_run_transition(RunState.RUNNING, RunState.EXPIRED)
    with pytest.raises(IllegalTransition):
        check_run_transition(RunState.SUCCEEDED, RunState.RUNNING)
    with pytest.raises(IllegalTransition):
        check_run_transition(RunState.QUEUED, RunState.SUCCEEDED)
