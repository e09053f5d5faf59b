"""Queries and compare-and-set transitions over the SQL record (the only writer of lifecycle state).

Every state change is ``UPDATE … WHERE id = ? AND state = ?`` with a row-count check, so two
dispatchers (or a zombie and its successor) can never both move the same motion or stage run.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Any

from sqlalchemy import func, insert, select, update
from sqlalchemy.orm import Session

from services import lifecycle
from services.lifecycle import TERMINAL, MotionState, RunState
from services.models import Batch, Motion, Prompt, StageRun, utcnow


@dataclass(frozen=True)
class PromptIn:
    text: str
    details: dict[str, Any]


# --- batches -------------------------------------------------------------------------------------
def create_batch(
    session: Session,
    prompts: Sequence[PromptIn],
    settings: dict[str, Any],
    candidates_per_prompt: int = 1,
    name: str = "",
    idempotency_key: str | None = None,
    submitted_by: int | None = None,
) -> tuple[Batch, bool]:
    """Insert a batch with its prompts and candidate motions; (batch, created).

    With an idempotency key already used, returns that earlier batch and created=False.
    """
    if idempotency_key is not None:
        existing = session.scalar(select(Batch).where(Batch.idempotency_key == idempotency_key))
        if existing is not None:
            return existing, False
    batch = Batch(
        name=name,
        settings=settings,
        candidates_per_prompt=candidates_per_prompt,
        idempotency_key=idempotency_key,
        submitted_by=submitted_by,
    )
    session.add(batch)
    session.flush()
    now = utcnow()
    prompt_ids = session.scalars(
        insert(Prompt).returning(Prompt.id, sort_by_parameter_order=True),
        [{"batch_id": batch.id, "index": i, "text": p.text, "details": p.details} for i, p in enumerate(prompts)],
    ).all()
    session.execute(
        insert(Motion),
        [
            {
                "batch_id": batch.id,
                "prompt_id": pid,
                "candidate": c,
                "state": MotionState.PENDING,
                "created_at": now,
                "updated_at": now,
            }
            for pid in prompt_ids
            for c in range(candidates_per_prompt)
        ],
    )
    return batch, True


def cancel_batch(session: Session, batch_id: int) -> int:
    """Cancel every motion of the batch that has not ended; returns how many were cancelled."""
    now = utcnow()
    session.execute(update(Batch).where(Batch.id == batch_id, Batch.cancelled_at.is_(None)).values(cancelled_at=now))
    active = [s.value for s in lifecycle.ACTIVE]
    motion_ids = select(Motion.id).where(Motion.batch_id == batch_id, Motion.state.in_(active))
    session.execute(
        update(StageRun)
        .where(StageRun.motion_id.in_(motion_ids), StageRun.state.in_([RunState.QUEUED, RunState.RUNNING]))
        .values(state=RunState.CANCELLED, finished_at=now, lease_expires_at=None)
    )
    result = session.execute(
        update(Motion)
        .where(Motion.batch_id == batch_id, Motion.state.in_(active))
        .values(state=MotionState.CANCELLED, reason="batch cancelled", updated_at=now)
    )
    return result.rowcount


# --- motion transitions ----------------------------------------------------------------------------
def move_motion(
    session: Session,
    pipeline: Sequence[MotionState],
    motion_id: int,
    current: MotionState,
    target: MotionState,
    reason: str | None = None,
    end_stage: str | None = None,
) -> bool:
    lifecycle.check_motion_transition(pipeline, current, target)
    values: dict[str, Any] = {"state": target, "updated_at": utcnow()}
    if target in (MotionState.REJECTED, MotionState.FAILED):
        values.update(reason=reason, end_stage=end_stage or current)
    result = session.execute(update(Motion).where(Motion.id == motion_id, Motion.state == current).values(**values))
    return result.rowcount == 1


def start_pending(session: Session, pipeline: Sequence[MotionState], limit: int) -> int:
    """Move up to `limit` pending motions into the first stage, each with a queued first try."""
    first = pipeline[0]
    rows = session.execute(
        select(Motion.id, Motion.batch_id)
        .where(Motion.state == MotionState.PENDING)
        .order_by(Motion.id)
        .limit(limit)
        .with_for_update(skip_locked=True)
    ).all()
    started = 0
    for motion_id, batch_id in rows:
        if move_motion(session, pipeline, motion_id, MotionState.PENDING, first):
            session.add(StageRun(motion_id=motion_id, batch_id=batch_id, stage=first, attempt=1))
            started += 1
    return started


# --- stage runs ------------------------------------------------------------------------------------
def move_run(session: Session, run_id: int, current: RunState, target: RunState, **values: Any) -> bool:
    lifecycle.check_run_transition(current, target)
    result = session.execute(
        update(StageRun).where(StageRun.id == run_id, StageRun.state == current).values(state=target, **values)
    )
    return result.rowcount == 1


def claim_runs(session: Session, dispatcher: str, limit: int, lease_s: float) -> list[StageRun]:
    """Claim ready queued tries (``FOR UPDATE SKIP LOCKED`` where the database has it)."""
    if limit <= 0:
        return []
    session.flush()  # rows added in this session get their not_before before we take "now"
    now = utcnow()
    runs = session.scalars(
        select(StageRun)
        .join(Motion, Motion.id == StageRun.motion_id)
        .where(StageRun.state == RunState.QUEUED, StageRun.not_before <= now, Motion.state == StageRun.stage)
        .order_by(StageRun.not_before, StageRun.id)
        .limit(limit)
        .with_for_update(skip_locked=True, of=StageRun)
    ).all()
    claimed = []
    for run in runs:
        if move_run(
            session,
            run.id,
            RunState.QUEUED,
            RunState.RUNNING,
            dispatcher=dispatcher,
            started_at=now,
            heartbeat_at=now,
            lease_expires_at=now + timedelta(seconds=lease_s),
        ):
            session.refresh(run)
            claimed.append(run)
    return claimed


def renew_leases(session: Session, dispatcher: str, run_ids: Sequence[int], lease_s: float) -> int:
    if not run_ids:
        return 0
    now = utcnow()
    result = session.execute(
        update(StageRun)
        .where(StageRun.id.in_(run_ids), StageRun.dispatcher == dispatcher, StageRun.state == RunState.RUNNING)
        .values(heartbeat_at=now, lease_expires_at=now + timedelta(seconds=lease_s))
    )
    return result.rowcount


def _retry_or_fail(
    session: Session,
    pipeline: Sequence[MotionState],
    run: StageRun,
    error: str,
    max_attempts: int,
    backoff_s: float,
    backoff_max_s: float,
) -> None:
    stage = MotionState(run.stage)
    if run.attempt < max_attempts:
        delay = min(backoff_max_s, backoff_s * 2 ** (run.attempt - 1))
        session.add(
            StageRun(
                motion_id=run.motion_id,
                batch_id=run.batch_id,
                stage=run.stage,
                attempt=run.attempt + 1,
                not_before=utcnow() + timedelta(seconds=delay),
            )
        )
    else:
        move_motion(
            session,
            pipeline,
            run.motion_id,
            stage,
            MotionState.FAILED,
            reason=f"{run.stage} failed {run.attempt} times; last error: {error}",
            end_stage=run.stage,
        )


def record_failure(
    session: Session,
    pipeline: Sequence[MotionState],
    run_id: int,
    dispatcher: str,
    error: str,
    max_attempts: int,
    backoff_s: float,
    backoff_max_s: float,
) -> bool:
    run = session.get(StageRun, run_id)
    if run is None or run.dispatcher != dispatcher:
        return False
    if not move_run(
        session,
        run_id,
        RunState.RUNNING,
        RunState.FAILED,
        finished_at=utcnow(),
        error=error[:4000],
        lease_expires_at=None,
    ):
        return False  # expired or cancelled meanwhile: someone else owns what happens next
    _retry_or_fail(session, pipeline, run, error, max_attempts, backoff_s, backoff_max_s)
    return True


def record_success(
    session: Session,
    pipeline: Sequence[MotionState],
    run_id: int,
    dispatcher: str,
    passed: bool,
    outputs: dict[str, str],
    metrics: dict[str, Any],
    reason: str | None,
    worker: str,
) -> MotionState | None:
    """Record a finished try and move its motion on; returns the motion's new state, or None if this
    try no longer owned the motion (expired, cancelled) and nothing was recorded."""
    run = session.get(StageRun, run_id)
    if run is None or run.dispatcher != dispatcher:
        return None
    target = RunState.SUCCEEDED if passed else RunState.REJECTED
    if not move_run(
        session,
        run_id,
        RunState.RUNNING,
        target,
        finished_at=utcnow(),
        outputs=outputs,
        metrics=metrics,
        reason=reason,
        worker=worker,
        lease_expires_at=None,
    ):
        return None
    stage = MotionState(run.stage)
    if not passed:
        moved = move_motion(
            session, pipeline, run.motion_id, stage, MotionState.REJECTED, reason=reason, end_stage=run.stage
        )
        return MotionState.REJECTED if moved else None
    following = lifecycle.next_state(pipeline, stage)
    if not move_motion(session, pipeline, run.motion_id, stage, following):
        return None
    if following not in TERMINAL:
        session.add(StageRun(motion_id=run.motion_id, batch_id=run.batch_id, stage=following, attempt=1))
    return following


def expire_leases(
    session: Session,
    pipeline: Sequence[MotionState],
    max_attempts: int,
    backoff_s: float,
    backoff_max_s: float,
    now: datetime | None = None,
) -> int:
    """Re-dispatch tries whose lease ran out (their worker or dispatcher died)."""
    now = now or utcnow()
    runs = session.scalars(
        select(StageRun)
        .where(StageRun.state == RunState.RUNNING, StageRun.lease_expires_at < now)
        .with_for_update(skip_locked=True)
    ).all()
    expired = 0
    for run in runs:
        if move_run(
            session,
            run.id,
            RunState.RUNNING,
            RunState.EXPIRED,
            finished_at=now,
            error=f"lease expired (dispatcher {run.dispatcher})",
            lease_expires_at=None,
        ):
            _retry_or_fail(session, pipeline, run, "lease expired", max_attempts, backoff_s, backoff_max_s)
            expired += 1
    return expired


def release_runs(session: Session, dispatcher: str, run_ids: Sequence[int]) -> int:
    """Hand claimed tries back to the queue (a dispatcher stopping cleanly)."""
    if not run_ids:
        return 0
    result = session.execute(
        update(StageRun)
        .where(StageRun.id.in_(run_ids), StageRun.dispatcher == dispatcher, StageRun.state == RunState.RUNNING)
        .values(state=RunState.QUEUED, dispatcher=None, lease_expires_at=None, started_at=None)
    )
    return result.rowcount


def stage_inputs(session: Session, motion_id: int) -> dict[str, str]:
    """Outputs of the motion's successful tries, later stages overriding earlier names."""
    rows = session.scalars(
        select(StageRun)
        .where(StageRun.motion_id == motion_id, StageRun.state == RunState.SUCCEEDED)
        .order_by(StageRun.id)
    ).all()
    merged: dict[str, str] = {}
    for run in rows:
        merged.update(run.outputs or {})
    return merged


def state_counts(session: Session, batch_id: int | None = None) -> dict[str, int]:
    query = select(Motion.state, func.count()).group_by(Motion.state)
    if batch_id is not None:
        query = query.where(Motion.batch_id == batch_id)
    counts = dict.fromkeys((s.value for s in MotionState), 0)
    counts.update({state: n for state, n in session.execute(query).all()})
    return counts


def unfinished(session: Session, batch_id: int | None = None) -> int:
    query = select(func.count()).select_from(Motion).where(Motion.state.in_([s.value for s in lifecycle.ACTIVE]))
    if batch_id is not None:
        query = query.where(Motion.batch_id == batch_id)
    return int(session.scalar(query) or 0)
