"""The motion lifecycle as an explicit state machine — the one place its rules live.

    pending → generating → screening → extracting → semantic_gate → geometric_gate → alignment_gate → tracking
            → accepted
                 └────────────── any stage ──────────────┴─► rejected(stage, reason) | failed(error) | cancelled

A pipeline may run a subsequence of the stages (tests use three); the order never changes. Stage runs
(one per try of a stage) have their own small machine.
"""

from __future__ import annotations

from collections.abc import Sequence
from enum import StrEnum


class MotionState(StrEnum):
    PENDING = "pending"
    GENERATING = "generating"
    SCREENING = "screening"
    EXTRACTING = "extracting"
    SEMANTIC_GATE = "semantic_gate"
    GEOMETRIC_GATE = "geometric_gate"
    ALIGNMENT_GATE = "alignment_gate"  # before tracking: the expensive stage sees only motions that do as asked
    TRACKING = "tracking"
    ACCEPTED = "accepted"
    REJECTED = "rejected"
    FAILED = "failed"
    CANCELLED = "cancelled"


STAGES: tuple[MotionState, ...] = (
    MotionState.GENERATING,
    MotionState.SCREENING,
    MotionState.EXTRACTING,
    MotionState.SEMANTIC_GATE,
    MotionState.GEOMETRIC_GATE,
    MotionState.ALIGNMENT_GATE,
    MotionState.TRACKING,
)
TERMINAL: frozenset[MotionState] = frozenset(
    {MotionState.ACCEPTED, MotionState.REJECTED, MotionState.FAILED, MotionState.CANCELLED}
)
ACTIVE: frozenset[MotionState] = frozenset(MotionState) - TERMINAL


class RunState(StrEnum):
    QUEUED = "queued"  # waiting to be claimed (maybe not before a backoff time)
    RUNNING = "running"  # claimed by a dispatcher, holding a lease
    SUCCEEDED = "succeeded"  # the stage passed the motion on
    REJECTED = "rejected"  # the stage (a gate) rejected the motion, with a reason
    FAILED = "failed"  # the try raised; another try may follow
    # Lost with the machinery: its lease ran out (worker or dispatcher died), or its worker, actor or node died.
    EXPIRED = "expired"
    CANCELLED = "cancelled"


RUN_TRANSITIONS: dict[RunState, frozenset[RunState]] = {
    RunState.QUEUED: frozenset({RunState.RUNNING, RunState.CANCELLED}),
    RunState.RUNNING: frozenset(
        {
            RunState.SUCCEEDED,
            RunState.REJECTED,
            RunState.FAILED,
            RunState.EXPIRED,
            RunState.CANCELLED,
            RunState.QUEUED,
        }  # QUEUED: handed back by a dispatcher that stops cleanly
    ),
}


class IllegalTransition(ValueError):
    pass


def validate_pipeline(stages: Sequence[str]) -> tuple[MotionState, ...]:
    """A pipeline's stages: a non-empty subsequence of STAGES in lifecycle order."""
    parsed = tuple(MotionState(s) for s in stages)
    if not parsed:
        raise ValueError("a pipeline needs at least one stage")
    if any(s not in STAGES for s in parsed):
        raise ValueError(f"not a stage: {[s for s in parsed if s not in STAGES]}")
    positions = [STAGES.index(s) for s in parsed]
    if positions != sorted(set(positions)):
        raise ValueError(f"stages must follow the lifecycle order {list(STAGES)}, got {list(parsed)}")
    return parsed


def entry_state(pipeline: Sequence[MotionState], imported: bool) -> MotionState:
    """Where a pending motion starts: the first stage or, for one that brings its own video, the first stage
    after generation (a pipeline of generation alone has none: ACCEPTED, which the record does not take)."""
    if imported and pipeline[0] == MotionState.GENERATING:
        return next_state(pipeline, MotionState.GENERATING)
    return pipeline[0]


def next_state(pipeline: Sequence[MotionState], current: MotionState) -> MotionState:
    """Where a motion goes when `current` succeeds (pending → first stage, last stage → accepted)."""
    if current == MotionState.PENDING:
        return pipeline[0]
    if current not in pipeline:
        raise IllegalTransition(f"{current} is not a stage of this pipeline")
    i = pipeline.index(current)
    return pipeline[i + 1] if i + 1 < len(pipeline) else MotionState.ACCEPTED


def check_motion_transition(
    pipeline: Sequence[MotionState], current: MotionState, target: MotionState, imported: bool = False
) -> None:
    """Refuse an illegal move; ``imported``: the motion brought its video (it enters after generation)."""
    if current in TERMINAL:
        raise IllegalTransition(f"motion is already {current}")
    if target in (MotionState.REJECTED, MotionState.FAILED):
        if current == MotionState.PENDING:
            raise IllegalTransition("a pending motion can be cancelled, not rejected or failed")
        return
    if target == MotionState.CANCELLED:
        return
    if current == MotionState.PENDING:
        if target != entry_state(pipeline, imported):
            raise IllegalTransition(f"a pending motion{' that brought its video' * imported} enters at "
                                    f"{entry_state(pipeline, imported)}, not {target}")  # fmt: skip
        return
    if target != next_state(pipeline, current):
        raise IllegalTransition(f"{current} → {target} is not a legal move")


def check_run_transition(current: RunState, target: RunState) -> None:
    if target not in RUN_TRANSITIONS.get(current, frozenset()):
        raise IllegalTransition(f"stage run {current} → {target} is not a legal move")
