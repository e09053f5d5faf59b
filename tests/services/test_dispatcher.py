"""The dispatcher over real Ray (ray.init(num_cpus=2)) driving three small test stages."""

from __future__ import annotations

import time

import pyarrow.parquet as pq
import pytest
from sqlalchemy import func, select

from services import records
from services.acceptance import DatasetAcceptor
from services.db import DispatcherLockError
from services.dispatcher import Dispatcher
from services.models import Motion, StageRun
from services.records import PromptIn
from services.settings import Settings
from tests.services import stages

SPECS = stages.stage_specs(actors=2)


def _settings(**overrides) -> Settings:
    base = dict(
        max_in_flight=8,
        max_attempts=3,
        retry_backoff_s=0.05,
        retry_backoff_max_s=0.2,
        lease_s=30.0,
        heartbeat_s=0.5,
        reconcile_s=0.5,
        poll_s=0.05,
    )
    return Settings(**(base | overrides))


def _dispatcher(db, stores, settings=None, name=None, specs=SPECS) -> Dispatcher:
    acceptor = DatasetAcceptor(*stores)
    return Dispatcher(db, specs, stores[0], settings or _settings(), acceptor=acceptor, name=name)


def _finish(db, stores, specs, batch_id, settings) -> list[Motion]:
    """Run the batch to its end with these stages; its motions as they ended."""
    dispatcher = _dispatcher(db, stores, settings, specs=specs)
    try:
        assert dispatcher.run(batch_id, timeout_s=120)
    finally:
        dispatcher.stop()
    with db.session() as s:
        return list(s.scalars(select(Motion).where(Motion.batch_id == batch_id)).all())


def _submit(db, texts, stage_settings=None, candidates=1) -> int:
    with db.session() as s:
        batch, _ = records.create_batch(
            s, [PromptIn(t, {}) for t in texts], {"stages": stage_settings or {}}, candidates_per_prompt=candidates
        )
        return batch.id


def _assert_consistent(db, dataset, batch_id):
    """Every motion ended; the dataset holds exactly the accepted ones, each once."""
    with db.session() as s:
        assert records.unfinished(s, batch_id) == 0
        accepted = set(s.scalars(select(Motion.id).where(Motion.batch_id == batch_id, Motion.state == "accepted")))
        for motion in s.scalars(select(Motion).where(Motion.batch_id == batch_id, Motion.state != "accepted")):
            assert motion.reason, f"motion {motion.id} ended {motion.state} without a reason"
        # No stage succeeded twice for one motion (exactly-once recording).
        dup = s.execute(
            select(StageRun.motion_id, StageRun.stage, func.count())
            .where(StageRun.state == "succeeded")
            .group_by(StageRun.motion_id, StageRun.stage)
            .having(func.count() > 1)
        ).all()
        assert dup == []
    assert set(dataset.motion_ids()) == accepted
    return accepted


def test_a_batch_of_50_flows_through_three_stages(db, ray_local, stores):
    batch_id = _submit(db, [f"motion {i}" for i in range(25)] + [f"reject me {i}" for i in range(25)])
    dispatcher = _dispatcher(db, stores)
    try:
        assert dispatcher.run(batch_id, timeout_s=300)
    finally:
        dispatcher.stop()
    accepted = _assert_consistent(db, stores[1], batch_id)
    assert len(accepted) == 25
    with db.session() as s:
        counts = records.state_counts(s, batch_id)
        assert counts["rejected"] == 25
        rejected = s.scalar(select(Motion).where(Motion.state == "rejected"))
        assert rejected.end_stage == "extracting" and rejected.reason == "score 0.10 < 0.85"
        track = s.scalar(select(StageRun).where(StageRun.stage == "tracking"))
        assert track.metrics["success"] and track.worker and track.outputs["report"].endswith("report.json")
    # The index was refreshed when the batch finished; entries carry their language annotation at 50 Hz.
    assert pq.read_table(stores[1].root / "index.parquet").num_rows == 25
    entry = stores[1].read(min(accepted))
    assert entry.fps == 50.0 and entry.meta["prompt"].startswith("motion ")


def test_a_failing_stage_is_retried_then_fails_only_its_motion(db, ray_local, stores):
    batch_id = _submit(db, ["good 1", "doomed", "good 2"], {"generating": {"always_fail": ["doomed"]}})
    dispatcher = _dispatcher(db, stores)
    try:
        assert dispatcher.run(batch_id, timeout_s=120)
    finally:
        dispatcher.stop()
    _assert_consistent(db, stores[1], batch_id)
    with db.session() as s:
        doomed = s.scalar(select(Motion).join(Motion.prompt).where(Motion.state == "failed"))
        assert doomed.prompt.text == "doomed" and "cannot make" in doomed.reason
        tries = s.scalars(select(StageRun).where(StageRun.motion_id == doomed.id)).all()
        assert [t.attempt for t in tries] == [1, 2, 3] and all(t.error for t in tries)
        assert records.state_counts(s, batch_id)["accepted"] == 2


def test_a_worker_killed_mid_task_loses_nothing_and_spends_no_attempt(db, ray_local, stores):
    """A try lost with its worker is the machinery's failure, not the motion's: with one attempt each, the
    motions whose worker died are still tried again, and the lost tries are recorded as such."""
    texts = [f"m{i}" for i in range(6)]
    batch_id = _submit(db, texts, {"generating": {"kill_first_attempt": ["m1", "m4"]}})
    dispatcher = _dispatcher(db, stores, _settings(max_attempts=1))
    try:
        assert dispatcher.run(batch_id, timeout_s=180)
    finally:
        dispatcher.stop()
    accepted = _assert_consistent(db, stores[1], batch_id)
    assert len(accepted) == 6
    with db.session() as s:
        assert s.scalars(select(StageRun).where(StageRun.state == "failed")).all() == []
        lost = s.scalars(select(StageRun).where(StageRun.state == "expired")).all()
        assert len(lost) == 2 and all("Worker" in (r.error or "") or "died" in (r.error or "") for r in lost)


@pytest.mark.parametrize("clean", [True, False], ids=["clean-stop", "abandoned"])
def test_a_new_dispatcher_finishes_a_batch_another_one_left(db, ray_local, stores, clean):
    batch_id = _submit(db, [f"m{i}" for i in range(12)], {"generating": {"sleep": 0.2}, "extracting": {"sleep": 0.1}})
    first = _dispatcher(db, stores, _settings(lease_s=1.5), name="first")
    for _ in range(6):
        first.step()
    with db.session() as s:
        assert records.unfinished(s, batch_id) > 0
    if clean:
        first.stop(release=True)  # hands its claimed tries back
    else:
        first.stop(release=False)  # dies: its tries keep their leases until they run out
    second = _dispatcher(db, stores, _settings(lease_s=1.5), name="second")
    try:
        assert second.run(batch_id, timeout_s=120)
    finally:
        second.stop()
    accepted = _assert_consistent(db, stores[1], batch_id)
    assert len(accepted) == 12


def test_cancelling_a_batch_stops_its_work(db, ray_local, stores):
    batch_id = _submit(db, [f"m{i}" for i in range(10)], {"generating": {"sleep": 0.3}})
    dispatcher = _dispatcher(db, stores)
    try:
        for _ in range(3):
            dispatcher.step()
        with db.session() as s:
            records.cancel_batch(s, batch_id)
        assert dispatcher.run(batch_id, timeout_s=60)
        assert not dispatcher.in_flight
    finally:
        dispatcher.stop()
    with db.session() as s:
        assert records.state_counts(s, batch_id)["cancelled"] == 10
    assert stores[1].motion_ids() == []


def test_sqlite_allows_one_dispatcher_at_a_time(db, ray_local, stores):
    if db.dialect != "sqlite":
        pytest.skip("PostgreSQL runs several dispatchers")
    first = _dispatcher(db, stores)
    with pytest.raises(DispatcherLockError, match="another dispatcher"):
        _dispatcher(db, stores)
    first.stop()
    _dispatcher(db, stores).stop()  # free again once the first stopped


def test_the_dispatcher_refuses_stages_whose_needs_no_earlier_stage_makes(db, stores):
    from dataclasses import replace

    from workers.contract import ContractError

    needs_a_video = replace(SPECS[1], needs=frozenset({"video"}))
    with pytest.raises(ContractError, match=r"stage extracting needs \['video'\], which no earlier stage makes"):
        Dispatcher(db, [SPECS[0], needs_a_video, SPECS[2]], stores[0], _settings())
    makes_nothing = replace(SPECS[0], makes=frozenset())
    with pytest.raises(ContractError, match="the dataset needs"):
        Dispatcher(db, [makes_nothing], stores[0], _settings(), acceptor=DatasetAcceptor(*stores))


def test_settings_a_stage_cannot_parse_fail_the_motion_at_once_with_the_reason(db, ray_local, stores):
    batch_id = _submit(db, ["m1", "m2"], {"generating": {"sleep": "a while"}})
    dispatcher = _dispatcher(db, stores)
    try:
        assert dispatcher.run(batch_id, timeout_s=60)
    finally:
        dispatcher.stop()
    with db.session() as s:
        motions = s.scalars(select(Motion).where(Motion.batch_id == batch_id)).all()
        assert [m.state for m in motions] == ["failed", "failed"]
        assert all("settings for generating do not parse" in m.reason for m in motions)
        assert s.scalar(select(func.count()).select_from(StageRun).where(StageRun.batch_id == batch_id)) == 2


def test_a_stage_gets_the_prompt_as_written_and_only_what_it_needs(db, ray_local, stores):
    from workers.contract import StageSpec

    written = {"generation_prompt": "A robot moonwalks.", "description": "It glides.", "instruction": "Moonwalk!"}
    with db.session() as s:
        batch, _ = records.create_batch(s, [PromptIn("moonwalk", written)], {})
    specs = [SPECS[0], StageSpec("tracking", stages.echo, stages.Knobs, needs=stages.MOTION, num_cpus=0.5)]
    dispatcher = Dispatcher(db, specs, stores[0], _settings(), acceptor=DatasetAcceptor(*stores))
    try:
        assert dispatcher.run(batch.id, timeout_s=60)
    finally:
        dispatcher.stop()
    with db.session() as s:
        echoed = s.scalar(select(StageRun).where(StageRun.batch_id == batch.id, StageRun.stage == "tracking")).metrics
    assert echoed == {**written, "text": "moonwalk", "inputs": ["motion"], "robot": "go2", "seed": 0}


def _beating(folder) -> dict[str, float]:
    return {p.name: p.stat().st_mtime for p in folder.iterdir()}


def test_a_try_past_its_deadline_is_stopped_and_fails(db, ray_local, stores, tmp_path):
    from dataclasses import replace

    beats = tmp_path / "beats"
    beats.mkdir()
    specs = [replace(SPECS[0], max_duration_s=3.0), *SPECS[1:]]
    batch_id = _submit(db, ["forever 1", "forever 2"], {"generating": {"sleep": 600, "heartbeat_dir": str(beats)}})
    motions = _finish(db, stores, specs, batch_id, _settings(max_attempts=2))
    assert [m.state for m in motions] == ["failed", "failed"]
    assert all("ran longer than its 3 s limit" in m.reason for m in motions)
    before = _beating(beats)  # every try was stopped, not left running
    time.sleep(1.0)
    assert len(before) == 4 and _beating(beats) == before


def test_a_try_waiting_for_an_actor_slot_is_not_failed_by_its_time_limit(db, ray_local, stores):
    from dataclasses import replace

    if db.dialect == "postgresql":
        pytest.skip("the wait is in Ray's queue: one database is enough")
    # One actor runs one try at a time: the third of three 1.5-s tries waits 3 s, past the 2.5-s limit, to start.
    specs = [*SPECS[:2], replace(SPECS[2], actors=1, max_concurrency=1, max_duration_s=2.5)]
    batch_id = _submit(db, ["one", "two", "three"], {"tracking": {"sleep": 1.5}})
    motions = _finish(db, stores, specs, batch_id, _settings(max_attempts=1))
    assert [m.state for m in motions] == ["accepted"] * 3, [m.reason for m in motions]


@pytest.mark.parametrize("stage", ["generating", "tracking"], ids=["task", "actor"])
def test_cancel_stops_the_running_work_of_a_batch(db, ray_local, stores, tmp_path, stage):
    beats = tmp_path / "beats"
    beats.mkdir()
    batch_id = _submit(db, ["long 1", "long 2"], {stage: {"sleep": 600, "heartbeat_dir": str(beats)}})
    dispatcher = _dispatcher(db, stores)
    try:
        deadline = time.monotonic() + 60
        while len(list(beats.iterdir())) < 2 and time.monotonic() < deadline:
            dispatcher.step()
        with db.session() as s:
            records.cancel_batch(s, batch_id)
        assert dispatcher.run(batch_id, timeout_s=30) and not dispatcher.in_flight
        time.sleep(1.0)  # let a killed process's last touch land
        before = _beating(beats)
        time.sleep(1.0)
        assert len(before) == 2 and _beating(beats) == before
        if stage == "tracking":  # the actor that held the cancelled work was replaced and serves new tries
            other = _submit(db, ["after"])
            assert dispatcher.run(other, timeout_s=60)
            with db.session() as s:
                track = s.scalar(
                    select(StageRun).where(
                        StageRun.batch_id == other, StageRun.stage == "tracking", StageRun.state == "succeeded"
                    )
                )
                assert track.metrics["served_by_actor"] == 1  # a fresh actor
                assert track.attempt == 1  # a try sent while the fresh actor loads waits for it, spending nothing
    finally:
        dispatcher.stop()


def test_cancelling_tries_queued_in_an_actor_leaves_the_try_it_runs_alone(db, ray_local, stores, tmp_path):
    from dataclasses import replace

    if db.dialect == "postgresql":
        pytest.skip("the queue is Ray's: one database is enough")
    beats = tmp_path / "beats"
    beats.mkdir()
    specs = [*SPECS[:2], replace(SPECS[2], actors=1, max_concurrency=1)]
    release = tmp_path / "release"  # the first try runs until the others are queued behind it and cancelled
    knobs = {"tracking": {"sleep": 60, "heartbeat_dir": str(beats), "until_file": str(release)}}
    dispatcher = Dispatcher(db, specs, stores[0], _settings(), acceptor=DatasetAcceptor(*stores))

    def step_until(done, what: str) -> None:
        deadline = time.monotonic() + 60
        while not done():
            assert time.monotonic() < deadline, what
            dispatcher.step()

    running = _submit(db, ["first"], knobs)
    try:
        step_until(lambda: list(beats.iterdir()), "the first try never started tracking")
        queued = _submit(db, ["second", "third"], knobs)
        tracking = lambda: sum(i.stage == "tracking" for i in dispatcher.in_flight.values())  # noqa: E731
        step_until(lambda: tracking() == 3, "the other two never reached tracking")
        with db.session() as s:
            records.cancel_batch(s, queued)
        step_until(lambda: tracking() == 1, "the cancelled tries were not stopped")
        release.touch()
        assert dispatcher.run(running, timeout_s=60)
    finally:
        dispatcher.stop()
    with db.session() as s:
        track = s.scalar(select(StageRun).where(StageRun.batch_id == running, StageRun.stage == "tracking"))
        assert track.state == "succeeded" and track.attempt == 1  # its actor was not killed under it
    assert len(list(beats.iterdir())) == 1, sorted(p.name for p in beats.iterdir())  # the cancelled never started


def test_batches_take_turns_for_free_slots(db, ray_local, stores):
    # Tries long beside a worker's start-up jitter, so that the slots free up in the order they were taken.
    big = _submit(db, [f"big {i}" for i in range(10)], {"generating": {"sleep": 1.0}})
    small = _submit(db, ["small 1", "small 2"], {"generating": {"sleep": 1.0}})
    dispatcher = Dispatcher(db, SPECS[:1], stores[0], _settings(max_in_flight=2))
    try:
        assert dispatcher.run(small, timeout_s=60)
    finally:
        dispatcher.stop()
    with db.session() as s:
        starts = s.execute(
            select(StageRun.batch_id, StageRun.started_at)
            .where(StageRun.started_at.is_not(None))
            .order_by(StageRun.started_at, StageRun.id)
        ).all()
    first_four = [batch for batch, _ in starts[:4]]
    assert first_four.count(small) == 2, first_four  # not after all ten of the big batch
    assert big in first_four


def test_scores_a_database_would_refuse_are_stored_as_null_and_flagged(db, ray_local, stores):
    from workers.contract import StageSpec

    batch_id = _submit(db, ["odd"])
    specs = [SPECS[0], StageSpec("extracting", stages.odd_metrics, stages.Knobs, num_cpus=0.5), SPECS[2]]
    dispatcher = Dispatcher(db, specs, stores[0], _settings(), acceptor=DatasetAcceptor(*stores))
    try:
        assert dispatcher.run(batch_id, timeout_s=60)
    finally:
        dispatcher.stop()
    assert len(_assert_consistent(db, stores[1], batch_id)) == 1
    with db.session() as s:
        run = s.scalar(select(StageRun).where(StageRun.stage == "extracting"))
    assert run.metrics == {
        "reprojection_max_px": None, "score": None, "ok": 1.5, "note": "ab?c",
        "nonfinite": ["reprojection_max_px", "score"],
    }  # fmt: skip


def test_a_result_the_database_refuses_fails_that_try_and_the_queue_moves_on(db, ray_local, stores, monkeypatch):
    from sqlalchemy.exc import DataError

    real = records.record_success
    refused: list[int] = []

    def refuse_once(session, pipeline, run_id, *args, **kwargs):
        run = session.get(StageRun, run_id)
        if run.stage == "extracting" and not refused:
            refused.append(run_id)
            raise DataError("INSERT ...", {}, ValueError("the value the database refused: secret-ish"))
        return real(session, pipeline, run_id, *args, **kwargs)

    monkeypatch.setattr(records, "record_success", refuse_once)
    batch_id = _submit(db, ["a", "b", "c"])
    dispatcher = _dispatcher(db, stores)
    try:
        assert dispatcher.run(batch_id, timeout_s=120)
    finally:
        dispatcher.stop()
    assert len(_assert_consistent(db, stores[1], batch_id)) == 3  # the refused try was retried
    with db.session() as s:
        failed = s.get(StageRun, refused[0])
    assert failed.state == "failed" and failed.error == "the record refused this try's result (DataError)"
