"""Faults beyond a dying worker or dispatcher (see test_dispatcher.py for those): the database away for
a while, a Ray node removed mid-batch, a corrupt artifact between real stages. In every case no accepted
motion is lost or duplicated and every motion ends in a terminal state with a reason."""

from __future__ import annotations

import threading
import time
from dataclasses import replace

import pytest
from sqlalchemy import create_engine, select, text

from services import records
from services.acceptance import DatasetAcceptor
from services.dispatcher import Dispatcher
from services.models import Motion, StageRun
from tests.services.test_dispatcher import SPECS, _assert_consistent, _dispatcher, _settings, _submit


def _outage(pg_url: str, start_after_s: float, seconds: float) -> threading.Thread:
    """Make the test database refuse connections (and drop the open ones) for a while."""
    name = pg_url.rsplit("/", 1)[1]
    admin = create_engine(pg_url.rsplit("/", 1)[0] + "/postgres", isolation_level="AUTOCOMMIT")

    def run() -> None:
        time.sleep(start_after_s)
        with admin.connect() as conn:
            conn.execute(text(f'ALTER DATABASE "{name}" ALLOW_CONNECTIONS false'))
            conn.execute(text(f"SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE datname = '{name}'"))
            time.sleep(seconds)
            conn.execute(text(f'ALTER DATABASE "{name}" ALLOW_CONNECTIONS true'))
        admin.dispose()

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


def test_the_database_away_for_seconds_loses_nothing(db, ray_local, stores, request, capfd):
    if db.engine.dialect.name != "postgresql":
        pytest.skip("an outage of the server database; SQLite lives in the dispatcher's own process")
    batch_id = _submit(
        db, [f"motion {i}" for i in range(24)], {"generating": {"sleep": 0.2}, "tracking": {"sleep": 0.2}}
    )
    outage = _outage(request.getfixturevalue("pg_url"), start_after_s=2.0, seconds=3.0)
    dispatcher = _dispatcher(db, stores)
    try:
        assert dispatcher.run(batch_id, timeout_s=300)
    finally:
        dispatcher.stop()
        outage.join()
    assert len(_assert_consistent(db, stores[1], batch_id)) == 24
    logs = capfd.readouterr()
    assert "database_unavailable" in logs.out + logs.err  # the outage did hit the dispatcher


def test_a_ray_node_removed_mid_batch_loses_nothing(db, stores, tmp_path):
    """A three-node cluster (head + two workers with a custom 'tracking' resource); one worker is
    removed while it runs tries. Its tries fail over (Ray errors, or leases that expire) and rerun."""
    import os

    import ray
    from ray.cluster_utils import Cluster

    if db.dialect == "sqlite":
        pytest.skip("a cluster's control plane runs on PostgreSQL; the other recovery tests run on both databases")
    if ray.is_initialized():
        ray.shutdown()  # the session's local instance makes way for the cluster
    cluster = Cluster(
        initialize_head=True,
        head_node_args={"num_cpus": 1, "include_dashboard": False},
    )
    workers = [cluster.add_node(num_cpus=1, resources={"tracking": 2}) for _ in range(2)]
    cluster.wait_for_nodes()
    ray.init(address=cluster.address, runtime_env={"env_vars": {"PYTHONPATH": os.getcwd()}}, log_to_driver=False)
    try:
        specs = [*SPECS[:2], replace(SPECS[2], num_cpus=0.1, resources={"tracking": 1}, actors=2)]
        batch_id = _submit(db, [f"motion {i}" for i in range(16)], {"tracking": {"sleep": 0.5}})
        # Tries lost with the node spend no attempt, and their backoff outlasts the actors' restart (seconds).
        settings = _settings(
            lease_s=3.0, heartbeat_s=0.5, reconcile_s=0.5, retry_backoff_s=0.5, retry_backoff_max_s=4.0
        )
        from services.acceptance import DatasetAcceptor

        dispatcher = Dispatcher(db, specs, stores[0], settings, acceptor=DatasetAcceptor(*stores))
        removed = threading.Event()

        def remove_when_busy() -> bool:
            if not removed.is_set() and any(i.stage == "tracking" for i in dispatcher.in_flight.values()):
                cluster.remove_node(workers[0])
                removed.set()
            return False

        try:
            assert dispatcher.run(batch_id, timeout_s=300, should_stop=remove_when_busy)
        finally:
            dispatcher.stop()
        assert removed.is_set()
        assert len(_assert_consistent(db, stores[1], batch_id)) == 16
    finally:
        ray.shutdown()
        cluster.shutdown()


def test_a_corrupt_artifact_is_rejected_by_the_stage_that_reads_it(db, ray_local, stores):
    from pipeline.gates.screening import ScreeningSettings
    from services.models import Motion
    from tests.services import stages
    from workers import stages as real
    from workers.contract import Artifact, StageSpec

    clip = frozenset({Artifact.VIDEO, Artifact.VIDEO_META})
    specs = [
        StageSpec("generating", stages.corrupt_video, makes=clip, num_cpus=0.5),
        StageSpec("screening", real.screen, ScreeningSettings, needs=clip, num_cpus=0.5),
    ]
    batch_id = _submit(db, ["sit", "bow", "nod"])
    dispatcher = Dispatcher(db, specs, stores[0], _settings())  # no stage makes a motion: nothing to accept
    try:
        assert dispatcher.run(batch_id, timeout_s=120)
    finally:
        dispatcher.stop()
    assert _assert_consistent(db, stores[1], batch_id) == set()
    with db.session() as s:
        for motion in s.query(Motion).filter_by(batch_id=batch_id):
            assert motion.state == "rejected" and motion.end_stage == "screening"
            assert "unreadable video" in motion.reason


class _Crash(BaseException):
    """The dispatcher's process dies here (BaseException: nothing in the dispatcher catches it)."""


class _CrashesAfterTheDatasetWrite(DatasetAcceptor):
    """Writes the entry, then dies before the acceptance commits: the worst instant, forced, once."""

    def __call__(self, *args, **kwargs):
        super().__call__(*args, **kwargs)
        raise _Crash


def _die_between_write_and_commit(db, stores, batch_id) -> None:
    doomed = Dispatcher(db, SPECS, stores[0], _settings(lease_s=1.0), acceptor=_CrashesAfterTheDatasetWrite(*stores))
    with pytest.raises(_Crash):
        doomed.run(batch_id, timeout_s=120)
    doomed.stop(release=False)  # nothing more of it runs; its lease on the try stays until it expires
    with db.session() as s:
        assert s.scalar(select(Motion.state).where(Motion.batch_id == batch_id)) == "tracking"
    assert len(stores[1].motion_ids()) == 1  # the dataset holds a motion the record has not accepted


@pytest.mark.parametrize("then", ["accepted by a later try", "cancelled"])
def test_a_crash_between_the_dataset_write_and_the_commit_leaves_the_dataset_true_to_the_record(
    db, ray_local, stores, then
):
    batch_id = _submit(db, ["only one"])
    _die_between_write_and_commit(db, stores, batch_id)
    if then == "cancelled":
        with db.session() as s:
            records.cancel_batch(s, batch_id)
    dispatcher = _dispatcher(db, stores)  # a restart: it reconciles the dataset with the record first
    try:
        assert dispatcher.run(batch_id, timeout_s=120)
    finally:
        dispatcher.stop()
    accepted = _assert_consistent(db, stores[1], batch_id)
    if then == "cancelled":
        assert accepted == set() and stores[1].motion_ids() == []
        return
    (motion_id,) = accepted
    with db.session() as s:
        run = s.scalar(select(StageRun).where(StageRun.stage == "tracking", StageRun.state == "succeeded"))
    row = next(r for r in stores[1].rows() if r["motion_id"] == motion_id)
    assert row["run_id"] == run.id and run.attempt == 2  # written by the try that was recorded, not the dead one
    assert row["metrics"]["tracking"] == run.metrics


def test_an_expired_last_stage_try_takes_its_unrecorded_dataset_entry_with_it(db, ray_local, stores):
    batch_id = _submit(db, ["only one"])
    _die_between_write_and_commit(db, stores, batch_id)
    time.sleep(1.5)  # the dead dispatcher's lease runs out
    survivor = _dispatcher(db, stores)
    try:
        assert survivor.reconcile() == 1  # the reconciler alone, as a dispatcher that was running all along
        assert stores[1].motion_ids() == []
    finally:
        survivor.stop()
