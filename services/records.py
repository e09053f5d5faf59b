"""Queries and compare-and-set transitions over the SQL record (the only writer of lifecycle state).

Every state change is ``UPDATE … WHERE id = ? AND state = ?`` with a row-count check, so two
dispatchers (or a zombie and its successor) can never both move the same motion or stage run.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from typing import Any

from sqlalchemy import func, insert, select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from services import lifecycle
from services.lifecycle import TERMINAL, MotionState, RunState
from services.models import Batch, Motion, Prompt, StageRun, utcnow


@dataclass(frozen=True)
class PromptIn:
    text: str
    details: dict[str, Any]


# --- batches -------------------------------------------------------------------------------------
class IdempotencyConflict(ValueError):
    """An idempotency key used again with a different request."""


def replayed_batch(session: Session, submitted_by: int | None, key: str, digest: str | None) -> Batch | None:
    existing = session.scalar(select(Batch).where(Batch.submitted_by == submitted_by, Batch.idempotency_key == key))
    if existing is not None and existing.request_digest != digest:
        raise IdempotencyConflict(f"Idempotency-Key {key!r} was already used with a different request")
    return existing


def create_batch(
    session: Session,
    prompts: Sequence[PromptIn],
    settings: dict[str, Any],
    candidates_per_prompt: int = 1,
    name: str = "",
    idempotency_key: str | None = None,
    submitted_by: int | None = None,
    request_digest: str | None = None,
) -> tuple[Batch, bool]:
    """Insert a batch with its prompts and candidate motions; (batch, created).

    An idempotency key is the submitter's: used again with the same request (``request_digest``) it returns
    that earlier batch and created=False, with another request IdempotencyConflict. Concurrent requests with
    one key all get the one batch (the loser of the unique constraint reads the winner's).
    """
    if idempotency_key is not None:
        existing = replayed_batch(session, submitted_by, idempotency_key, request_digest)
        if existing is not None:
            return existing, False
    batch = Batch(
        name=name,
        settings=settings,
        candidates_per_prompt=candidates_per_prompt,
        idempotency_key=idempotency_key,
        submitted_by=submitted_by,
        request_digest=request_digest,
    )
    try:
        with session.begin_nested():
            session.add(batch)
            session.flush()
    except IntegrityError:
        if idempotency_key is None:
            raise
        existing = replayed_batch(session, submitted_by, idempotency_key, request_digest)
        if existing is None:
            raise
        return existing, False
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


def active_motions_of(session: Session, submitted_by: int) -> int:
    """Motions of this API key's batches that have not ended."""
    active = [s.value for s in lifecycle.ACTIVE]
    return int(
        session.scalar(
            select(func.count())
            .select_from(Motion)
            .join(Batch, Batch.id == Motion.batch_id)
            .where(Batch.submitted_by == submitted_by, Motion.state.in_(active))
        )
        or 0
    )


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
    imported: bool = False,
) -> bool:
    lifecycle.check_motion_transition(pipeline, current, target, imported)
    values: dict[str, Any] = {"state": target, "updated_at": utcnow()}
    if target in (MotionState.REJECTED, MotionState.FAILED):
        values.update(reason=reason, end_stage=end_stage or current)
    elif reason is not None:
        values["reason"] = reason
    result = session.execute(update(Motion).where(Motion.id == motion_id, Motion.state == current).values(**values))
    return result.rowcount == 1


IMPORT_WORKER = "import"  # the worker of the generation try a motion that brought its video records as done


def start_pending(session: Session, pipeline: Sequence[MotionState], limit: int) -> int:
    """Move up to `limit` pending motions into their first stage, each with a queued first try. A motion whose
    prompt brought its video (``details["imported"]``: the artifacts generation would have made) gets a
    generation try recorded as done with them and starts after it."""
    rows = session.execute(
        select(Motion.id, Motion.batch_id, Prompt.details)
        .join(Prompt, Prompt.id == Motion.prompt_id)
        .where(Motion.state == MotionState.PENDING)
        .order_by(Motion.id)
        .limit(limit)
        .with_for_update(skip_locked=True, of=Motion)
    ).all()
    started = 0
    for motion_id, batch_id, details in rows:
        imported = (details or {}).get("imported")
        first = lifecycle.entry_state(pipeline, imported is not None)
        if first in TERMINAL:  # a pipeline of generation alone: nothing to do for a video brought
            move_motion(session, pipeline, motion_id, MotionState.PENDING, MotionState.CANCELLED,
                        reason="the pipeline has no stage after generation for a video the batch brought")  # fmt: skip
            continue
        if not move_motion(session, pipeline, motion_id, MotionState.PENDING, first, imported=imported is not None):
            continue
        if imported is not None:  # recorded whatever the pipeline: the stages after find the clip as its output
            now = utcnow()
            session.add(
                StageRun(
                    motion_id=motion_id, batch_id=batch_id, stage=MotionState.GENERATING, attempt=1,
                    state=RunState.SUCCEEDED, outputs=imported, metrics={"imported": True}, worker=IMPORT_WORKER,
                    started_at=now, finished_at=now,
                )
            )  # fmt: skip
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
    """Claim ready queued tries, batches sharing the slots: a batch's n-th oldest ready try ranks n plus the
    tries it already has running, so the batch with the fewest in flight goes next and a large batch cannot
    starve a small one. Rows are locked ``FOR UPDATE SKIP LOCKED`` where the database has it (PostgreSQL
    forbids that beside a window function, hence two statements)."""
    if limit <= 0:
        return []
    session.flush()  # rows added in this session get their not_before before we take "now"
    now = utcnow()
    turn = func.row_number().over(partition_by=StageRun.batch_id, order_by=(StageRun.not_before, StageRun.id))
    ready = (
        select(StageRun.id, StageRun.batch_id, turn.label("turn"))
        .join(Motion, Motion.id == StageRun.motion_id)
        .where(StageRun.state == RunState.QUEUED, StageRun.not_before <= now, Motion.state == StageRun.stage)
        .subquery()
    )
    running = (
        select(StageRun.batch_id, func.count().label("n"))
        .where(StageRun.state == RunState.RUNNING)
        .group_by(StageRun.batch_id)
        .subquery()
    )
    rank = ready.c.turn + func.coalesce(running.c.n, 0)
    picked = session.scalars(
        select(ready.c.id)
        .outerjoin(running, running.c.batch_id == ready.c.batch_id)
        .where(ready.c.turn <= limit)
        .order_by(rank, ready.c.id)
        .limit(limit)
    ).all()
    if not picked:
        return []
    runs = session.scalars(
        select(StageRun)
        .where(StageRun.id.in_(picked), StageRun.state == RunState.QUEUED)
        .order_by(StageRun.id)
        .with_for_update(skip_locked=True)
    ).all()
    order = {run_id: i for i, run_id in enumerate(picked)}
    runs = sorted(runs, key=lambda r: order[r.id])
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
    limit: int,
    backoff_s: float,
    backoff_max_s: float,
    lost: bool = False,
) -> None:
    """Queue the next try, unless this stage has had ``limit`` tries end as this one did: failed, or ``lost``
    (expired). The two are counted apart, so that tries lost with a worker spend none of the motion's attempts."""
    stage = MotionState(run.stage)
    ended_as = RunState.EXPIRED if lost else RunState.FAILED
    spent = session.scalar(
        select(func.count()).where(
            StageRun.motion_id == run.motion_id, StageRun.stage == run.stage, StageRun.state == ended_as
        )
    )
    if spent < limit:
        delay = min(backoff_max_s, backoff_s * 2 ** (spent - 1))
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
        what = "lost its try" if lost else "failed"
        move_motion(
            session,
            pipeline,
            run.motion_id,
            stage,
            MotionState.FAILED,
            reason=f"{run.stage} {what} {spent} times; last error: {error}",
            end_stage=run.stage,
        )


def record_failure(
    session: Session,
    pipeline: Sequence[MotionState],
    run_id: int,
    dispatcher: str,
    error: str,
    limit: int,
    backoff_s: float,
    backoff_max_s: float,
    lost: bool = False,
) -> bool:
    """A try that raised (failed), or with ``lost`` one lost with the machinery (expired); another follows unless
    ``limit`` tries of the stage have ended so."""
    run = session.get(StageRun, run_id)
    if run is None or run.dispatcher != dispatcher:
        return False
    if not move_run(
        session,
        run_id,
        RunState.RUNNING,
        RunState.EXPIRED if lost else RunState.FAILED,
        finished_at=utcnow(),
        error=error[:4000],
        lease_expires_at=None,
    ):
        return False  # expired or cancelled meanwhile: someone else owns what happens next
    _retry_or_fail(session, pipeline, run, error, limit, backoff_s, backoff_max_s, lost=lost)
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
    max_lost_tries: int,
    backoff_s: float,
    backoff_max_s: float,
    now: datetime | None = None,
) -> list[tuple[int, str]]:
    """Re-dispatch tries whose lease ran out (their worker or dispatcher died); the (motion id, stage) of each."""
    now = now or utcnow()
    runs = session.scalars(
        select(StageRun)
        .where(StageRun.state == RunState.RUNNING, StageRun.lease_expires_at < now)
        .with_for_update(skip_locked=True)
    ).all()
    expired = []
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
            _retry_or_fail(session, pipeline, run, "lease expired", max_lost_tries, backoff_s, backoff_max_s, lost=True)
            expired.append((run.motion_id, run.stage))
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


def accepting_runs(session: Session, last_stage: str) -> dict[int, int]:
    """Accepted motion id → the id of the last-stage try that accepted it."""
    rows = session.execute(
        select(Motion.id, StageRun.id)
        .join(StageRun, StageRun.motion_id == Motion.id)
        .where(Motion.state == MotionState.ACCEPTED, StageRun.stage == last_stage, StageRun.state == RunState.SUCCEEDED)
    ).all()
    return dict(rows)


@dataclass(frozen=True)
class Backlog:
    pending: int  # motions not started
    queued: int  # tries ready to run
    running: int
    oldest_queued_s: float | None  # how long the oldest ready try has waited


def backlog(session: Session) -> Backlog:
    now = utcnow()
    pending = session.scalar(select(func.count()).select_from(Motion).where(Motion.state == MotionState.PENDING))
    queued, oldest = session.execute(
        select(func.count(), func.min(StageRun.not_before)).where(
            StageRun.state == RunState.QUEUED, StageRun.not_before <= now
        )
    ).one()
    running = session.scalar(select(func.count()).select_from(StageRun).where(StageRun.state == RunState.RUNNING))
    if oldest is not None and oldest.tzinfo is None:  # SQLite's aggregate bypasses the column type
        oldest = oldest.replace(tzinfo=UTC)
    waited = (now - oldest).total_seconds() if oldest is not None else None
    return Backlog(int(pending or 0), int(queued or 0), int(running or 0), waited)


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
