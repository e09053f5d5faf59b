"""Read-side queries for the API and dashboard: listings, details, the gate funnel, distributions."""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from sqlalchemy import func, select
from sqlalchemy.orm import Session, selectinload

from pipeline.tracking.criteria import ERRORS
from services.lifecycle import STAGES, MotionState, RunState
from services.models import Batch, Motion, StageRun
from services.records import IMPORT_WORKER

# Gate metrics worth a histogram on the dashboard, by stage.
DISTRIBUTION_METRICS: dict[str, tuple[str, ...]] = {
    "semantic_gate": ("similarity",),
    "geometric_gate": ("reprojection_mean_px", "reprojection_max_px"),
    "alignment_gate": ("alignment_score", "alignment_confidence"),
    "tracking": ERRORS,
}
DISTRIBUTION_SAMPLE = 5000  # latest tries per stage that feed a histogram


@dataclass
class MotionPage:
    items: list[Motion]
    next_cursor: int | None


def list_motions(
    session: Session,
    batch_id: int | None = None,
    state: str | None = None,
    stage: str | None = None,
    cursor: int | None = None,
    limit: int = 50,
) -> MotionPage:
    """Motions by id (newest first); `cursor` is the last id of the previous page."""
    query = select(Motion).order_by(Motion.id.desc()).limit(limit + 1)
    if batch_id is not None:
        query = query.where(Motion.batch_id == batch_id)
    if state is not None:
        query = query.where(Motion.state == state)
    if stage is not None:  # motions now in that stage, or ended there
        query = query.where((Motion.state == stage) | (Motion.end_stage == stage))
    if cursor is not None:
        query = query.where(Motion.id < cursor)
    rows = list(session.scalars(query.options(selectinload(Motion.prompt), selectinload(Motion.runs))))
    more = len(rows) > limit
    rows = rows[:limit]
    return MotionPage(rows, rows[-1].id if more and rows else None)


def get_motion(session: Session, motion_id: int) -> Motion | None:
    return session.scalar(
        select(Motion).where(Motion.id == motion_id).options(selectinload(Motion.runs), selectinload(Motion.prompt))
    )


def list_batches(session: Session, cursor: int | None = None, limit: int = 50) -> tuple[list[Batch], int | None]:
    query = select(Batch).order_by(Batch.id.desc()).limit(limit + 1)
    if cursor is not None:
        query = query.where(Batch.id < cursor)
    rows = list(session.scalars(query))
    more = len(rows) > limit
    rows = rows[:limit]
    return rows, (rows[-1].id if more and rows else None)


def batch_state_counts(session: Session, batch_ids: list[int]) -> dict[int, dict[str, int]]:
    counts: dict[int, dict[str, int]] = {b: dict.fromkeys((s.value for s in MotionState), 0) for b in batch_ids}
    if batch_ids:
        rows = session.execute(
            select(Motion.batch_id, Motion.state, func.count())
            .where(Motion.batch_id.in_(batch_ids))
            .group_by(Motion.batch_id, Motion.state)
        ).all()
        for batch_id, state, n in rows:
            counts[batch_id][state] = n
    return counts


@dataclass
class GateRow:
    stage: str
    entered: int = 0  # motions that reached the stage
    passed: int = 0
    rejected: int = 0
    failed: int = 0
    in_progress: int = 0
    cancelled: int = 0

    @property
    def pass_rate(self) -> float | None:
        decided = self.passed + self.rejected
        return self.passed / decided if decided else None


@dataclass
class Stats:
    total: int
    states: dict[str, int]
    funnel: list[GateRow]
    rejection_reasons: dict[str, dict[str, int]]
    distributions: dict[str, dict[str, dict[str, Any]]] = field(default_factory=dict)
    imported: int = 0  # motions that brought their video: in no generation row, entered at the next stage
    # The tracking gate's decisions by the path each took (zero_shot, fine_tune, scratch, infeasible):
    # {path: {"accepted": n, "rejected": n}}
    tracking_paths: dict[str, dict[str, int]] = field(default_factory=dict)


def _histogram(values: list[float], bins: int = 20) -> dict[str, Any]:
    arr = np.asarray(values, dtype=float)
    arr = arr[np.isfinite(arr)]
    if arr.size == 0:
        return {"count": 0, "edges": [], "counts": []}
    counts, edges = np.histogram(arr, bins=bins)
    return {
        "count": int(arr.size),
        "mean": float(arr.mean()),
        "p50": float(np.median(arr)),
        "min": float(arr.min()),
        "max": float(arr.max()),
        "edges": edges.tolist(),
        "counts": counts.tolist(),
    }


def stats(session: Session, batch_id: int | None = None) -> Stats:
    motion_filter = [] if batch_id is None else [Motion.batch_id == batch_id]
    states = dict.fromkeys((s.value for s in MotionState), 0)
    states.update(
        dict(session.execute(select(Motion.state, func.count()).where(*motion_filter).group_by(Motion.state)).all())
    )
    generated = StageRun.worker.is_(None) | (StageRun.worker != IMPORT_WORKER)  # a brought video was not generated
    runs = select(StageRun.stage, StageRun.state, func.count()).where(generated)
    first_tries = select(StageRun.stage, func.count()).where(StageRun.attempt == 1, generated)
    imported = select(func.count()).select_from(StageRun).where(StageRun.worker == IMPORT_WORKER)
    if batch_id is not None:
        runs, first_tries = runs.where(StageRun.batch_id == batch_id), first_tries.where(StageRun.batch_id == batch_id)
        imported = imported.where(StageRun.batch_id == batch_id)
    # Each (motion, stage) has one first try and at most one success or cancellation, so plain counts
    # equal distinct-motion counts here, and the (stage, state, attempt) index answers them.
    by_stage: dict[str, dict[str, int]] = defaultdict(dict)
    for stage, run_state, n in session.execute(runs.group_by(StageRun.stage, StageRun.state)).all():
        by_stage[stage][run_state] = n
    entered = dict(session.execute(first_tries.group_by(StageRun.stage)).all())
    ended = session.execute(
        select(Motion.end_stage, Motion.state, func.count())
        .where(*motion_filter, Motion.end_stage.is_not(None))
        .group_by(Motion.end_stage, Motion.state)
    ).all()
    ended_at: dict[str, dict[str, int]] = defaultdict(dict)
    for stage, state, n in ended:
        ended_at[stage][state] = n
    funnel = []
    for stage in STAGES:
        if stage.value not in entered:
            continue
        funnel.append(
            GateRow(
                stage=stage.value,
                entered=entered[stage.value],
                passed=by_stage[stage.value].get(RunState.SUCCEEDED, 0),
                rejected=ended_at[stage.value].get(MotionState.REJECTED, 0),
                failed=ended_at[stage.value].get(MotionState.FAILED, 0),
                in_progress=states.get(stage.value, 0),
                cancelled=by_stage[stage.value].get(RunState.CANCELLED, 0),
            )
        )
    reasons: dict[str, dict[str, int]] = defaultdict(dict)
    for stage, reason, n in session.execute(
        select(Motion.end_stage, Motion.reason, func.count())
        .where(*motion_filter, Motion.state == MotionState.REJECTED)
        .group_by(Motion.end_stage, Motion.reason)
        .order_by(func.count().desc())
        .limit(200)
    ).all():
        reasons[stage][_reason_kind(reason)] = reasons[stage].get(_reason_kind(reason), 0) + n
    distributions: dict[str, dict[str, dict[str, Any]]] = {}
    for stage, names in DISTRIBUTION_METRICS.items():
        sample = select(StageRun.metrics).where(
            StageRun.stage == stage, StageRun.state.in_([RunState.SUCCEEDED, RunState.REJECTED])
        )
        if batch_id is not None:
            sample = sample.where(StageRun.batch_id == batch_id)
        rows = session.scalars(sample.order_by(StageRun.id.desc()).limit(DISTRIBUTION_SAMPLE)).all()
        if rows:
            distributions[stage] = {
                name: _histogram([m[name] for m in rows if isinstance(m.get(name), int | float)]) for name in names
            }
    return Stats(
        sum(states.values()), states, funnel, dict(reasons), distributions, session.scalar(imported) or 0,
        _tracking_paths(session, batch_id),
    )  # fmt: skip


def _tracking_paths(session: Session, batch_id: int | None) -> dict[str, dict[str, int]]:
    """How many tracking decisions took each path (the stage's ``path`` metric), accepted and rejected;
    "unrecorded": a decision from before paths were recorded."""
    path = StageRun.metrics["path"].as_string()
    decided = StageRun.state.in_((RunState.SUCCEEDED, RunState.REJECTED))
    query = select(path, StageRun.state, func.count()).where(StageRun.stage == MotionState.TRACKING, decided)
    if batch_id is not None:
        query = query.where(StageRun.batch_id == batch_id)
    paths: dict[str, dict[str, int]] = defaultdict(lambda: dict.fromkeys(("accepted", "rejected"), 0))
    for name, state, n in session.execute(query.group_by(path, StageRun.state)).all():
        paths[name or "unrecorded"]["accepted" if state == RunState.SUCCEEDED else "rejected"] += n
    return dict(paths)


def _reason_kind(reason: str | None) -> str:
    """Group reasons by their wording before the numbers ("similarity 0.71 < 0.85" → "similarity")."""
    if not reason:
        return "unspecified"
    words = []
    for word in reason.split():
        if any(ch.isdigit() for ch in word):
            break
        words.append(word)
    return " ".join(words) or reason[:40]
