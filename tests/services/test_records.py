"""The SQL record on SQLite and PostgreSQL: batches, compare-and-set moves, claims, leases, cancel."""

from __future__ import annotations

from datetime import timedelta

import pytest
from sqlalchemy import inspect, select, update

from services import records
from services.lifecycle import MotionState, RunState, validate_pipeline
from services.models import Motion, StageRun, utcnow
from services.records import PromptIn

PIPELINE = validate_pipeline(["generating", "extracting", "tracking"])


def _batch(db, n=3, candidates=2, key=None):
    with db.session() as s:
        batch, created = records.create_batch(
            s,
            [PromptIn(f"prompt {i}", {"instruction": f"do {i}"}) for i in range(n)],
            settings={"gates": {"semantic": 0.85}},
            candidates_per_prompt=candidates,
            idempotency_key=key,
        )
        return batch.id, created


def test_migrations_create_the_schema(db):
    tables = set(inspect(db.engine).get_table_names())
    assert {"batches", "prompts", "motions", "stage_runs", "api_keys", "alembic_version"} <= tables


def test_sqlite_runs_in_wal_mode(db):
    if db.dialect != "sqlite":
        pytest.skip("SQLite only")
    with db.engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"


def test_a_batch_holds_prompts_and_candidate_motions_with_its_settings(db):
    batch_id, created = _batch(db, n=3, candidates=2)
    assert created
    with db.session() as s:
        counts = records.state_counts(s, batch_id)
        assert counts["pending"] == 6
        motions = s.scalars(select(Motion).where(Motion.batch_id == batch_id).order_by(Motion.id)).all()
        assert [m.candidate for m in motions] == [0, 1, 0, 1, 0, 1]
        assert motions[0].prompt.batch.settings == {"gates": {"semantic": 0.85}}
        assert motions[2].prompt.details == {"instruction": "do 1"}


def test_idempotency_key_returns_the_first_batch(db):
    first, _ = _batch(db, key="abc")
    again, created = _batch(db, key="abc")
    assert again == first and not created
    with db.session() as s:
        assert records.state_counts(s)["pending"] == 6


def test_compare_and_set_lets_only_one_mover_win(db):
    _batch(db, n=1, candidates=1)
    with db.session() as s:
        motion_id = s.scalar(select(Motion.id))
        assert records.move_motion(s, PIPELINE, motion_id, MotionState.PENDING, MotionState.GENERATING)
        assert not records.move_motion(s, PIPELINE, motion_id, MotionState.PENDING, MotionState.GENERATING)


def test_claims_lease_and_record_a_try(db):
    _batch(db, n=2, candidates=1)
    with db.session() as s:
        assert records.start_pending(s, PIPELINE, limit=10) == 2
    with db.session() as s:
        runs = records.claim_runs(s, "d1", limit=10, lease_s=30)
        assert len(runs) == 2 and all(r.state == RunState.RUNNING and r.lease_expires_at > utcnow() for r in runs)
    with db.session() as s:
        assert records.claim_runs(s, "d2", limit=10, lease_s=30) == []  # nothing left to claim
        state = records.record_success(s, PIPELINE, runs[0].id, "d1", True, {"motion": "k"}, {"x": 1}, None, "w")
        assert state == MotionState.EXTRACTING
        # A dispatcher that does not own the try cannot record it.
        assert records.record_success(s, PIPELINE, runs[1].id, "d2", True, {}, {}, None, "w") is None
    with db.session() as s:
        nxt = s.scalar(select(StageRun).where(StageRun.stage == "extracting"))
        assert nxt.state == RunState.QUEUED and nxt.attempt == 1
        assert records.stage_inputs(s, runs[0].motion_id) == {"motion": "k"}


def test_failures_retry_with_backoff_then_fail_the_motion(db):
    _batch(db, n=1, candidates=1)
    with db.session() as s:
        records.start_pending(s, PIPELINE, limit=1)
    for attempt in (1, 2):
        with db.session() as s:
            s.execute(update(StageRun).values(not_before=utcnow() - timedelta(seconds=1)))
            (run,) = records.claim_runs(s, "d", 1, 30)
            assert run.attempt == attempt
            assert records.record_failure(s, PIPELINE, run.id, "d", "boom", limit=2, backoff_s=5, backoff_max_s=60)
    with db.session() as s:
        motion = s.scalar(select(Motion))
        assert motion.state == MotionState.FAILED and motion.end_stage == "generating"
        assert "failed 2 times" in motion.reason and "boom" in motion.reason


def test_tries_lost_with_their_worker_are_counted_apart_from_the_motions_attempts(db):
    _batch(db, n=1, candidates=1)
    with db.session() as s:
        records.start_pending(s, PIPELINE, limit=1)

    def end_next_try(lost: bool) -> None:
        with db.session() as s:
            s.execute(update(StageRun).values(not_before=utcnow() - timedelta(seconds=1)))
            (run,) = records.claim_runs(s, "d", 1, 30)
            error = "ActorDiedError: gone" if lost else "boom"
            limit = 3 if lost else 2  # the dispatcher's max_lost_tries and max_attempts
            assert records.record_failure(s, PIPELINE, run.id, "d", error, limit, 0.0, 0.0, lost=lost)

    for lost in (True, True, False):  # two lost, one failed: one attempt of two spent
        end_next_try(lost)
    with db.session() as s:
        assert s.scalar(select(Motion)).state == MotionState.GENERATING
        assert [r.state for r in s.scalars(select(StageRun).order_by(StageRun.attempt))] == [
            RunState.EXPIRED, RunState.EXPIRED, RunState.FAILED, RunState.QUEUED,
        ]  # fmt: skip
    end_next_try(True)  # the third lost try: the motion fails, saying so
    with db.session() as s:
        motion = s.scalar(select(Motion))
        assert motion.state == MotionState.FAILED and "generating lost its try 3 times" in motion.reason


def test_backoff_delays_the_retry(db):
    _batch(db, n=1, candidates=1)
    with db.session() as s:
        records.start_pending(s, PIPELINE, limit=1)
        (run,) = records.claim_runs(s, "d", 1, 30)
        records.record_failure(s, PIPELINE, run.id, "d", "boom", limit=3, backoff_s=30, backoff_max_s=60)
    with db.session() as s:
        assert records.claim_runs(s, "d", 1, 30) == []  # not before 30 s from now


def test_expired_leases_are_requeued_and_the_old_owner_cannot_record(db):
    _batch(db, n=1, candidates=1)
    with db.session() as s:
        records.start_pending(s, PIPELINE, limit=1)
        (run,) = records.claim_runs(s, "dead", 1, lease_s=30)
    with db.session() as s:
        later = utcnow() + timedelta(seconds=31)
        assert records.expire_leases(s, PIPELINE, 3, 0.0, 0.0, now=later) == [(run.motion_id, run.stage)]
    with db.session() as s:
        assert records.record_success(s, PIPELINE, run.id, "dead", True, {}, {}, None, "w") is None
        retry = s.scalar(select(StageRun).where(StageRun.attempt == 2))
        assert retry.state == RunState.QUEUED
        assert s.get(StageRun, run.id).state == RunState.EXPIRED


def test_cancelling_a_batch_stops_its_pending_and_running_work(db):
    batch_id, _ = _batch(db, n=2, candidates=2)
    other, _ = _batch(db, n=1, candidates=1)
    with db.session() as s:
        records.start_pending(s, PIPELINE, limit=2)
        records.claim_runs(s, "d", 1, 30)
    with db.session() as s:
        assert records.cancel_batch(s, batch_id) == 4
    with db.session() as s:
        assert records.state_counts(s, batch_id)["cancelled"] == 4
        assert records.state_counts(s, other)["pending"] == 1
        assert records.unfinished(s, batch_id) == 0
        states = s.scalars(select(StageRun.state)).all()
        assert set(states) == {RunState.CANCELLED}


def test_postgres_claims_skip_rows_locked_by_another_dispatcher(db):
    if db.dialect != "postgresql":
        pytest.skip("SKIP LOCKED is a PostgreSQL feature; SQLite runs one dispatcher")
    _batch(db, n=4, candidates=1)
    with db.session() as s:
        records.start_pending(s, PIPELINE, limit=10)
    with db.session() as first:
        mine = records.claim_runs(first, "d1", 2, 30)  # rows stay locked until this commits
        with db.session() as second:
            theirs = records.claim_runs(second, "d2", 10, 30)
        assert len(mine) == 2 and len(theirs) == 2
        assert not {r.id for r in mine} & {r.id for r in theirs}


def test_migrations_downgrade_and_upgrade_an_existing_database(db):
    from alembic import command

    from services.db import alembic_config, migrate

    _batch(db, n=1, candidates=1)
    with db.session() as s:
        records.start_pending(s, PIPELINE, limit=1)
    db.engine.dispose()
    command.downgrade(alembic_config(db.url), "0001")
    assert "batch_id" not in {c["name"] for c in inspect(db.engine).get_columns("stage_runs")}
    migrate(db.url)
    db.engine.dispose()
    with db.session() as s:
        run = s.scalar(select(StageRun))
        assert run.batch_id == s.scalar(select(Motion.batch_id))
