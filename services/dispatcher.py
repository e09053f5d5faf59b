"""The dispatcher: claim ready work → submit to Ray → wait → record → move motions on.

One loop, synchronous and restartable. What it holds in memory (the in-flight refs) is only a cache
of what the SQL record already says: if the process dies, its leases run out and any dispatcher's
reconciler re-queues those tries. Work is at-least-once; recording is exactly-once (compare-and-set).
"""

from __future__ import annotations

import threading
import time
import traceback
import uuid
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import ray
import structlog
from pydantic import TypeAdapter, ValidationError
from sqlalchemy import select
from sqlalchemy.exc import DBAPIError, InterfaceError, OperationalError

from pipeline.gates.thresholds import GateThresholds
from pipeline.prompts.proposal import Proposal
from services import records
from services.db import Database
from services.lifecycle import MotionState, RunState, validate_pipeline
from services.models import Batch, Motion, Prompt, StageRun
from services.settings import Settings
from workers.artifacts import ArtifactStore, run_prefix
from workers.contract import StageContext, StageResult, StageSpec, check_contracts, storable_text
from workers.runtime import StageRunner

log = structlog.get_logger("unimo.dispatcher")
FLUSH_EVERY_S = 5.0
# The database cannot be reached (connections refused or dropped, SQLite busy): wait, lose nothing. Any other
# database error is about the data (a value it refuses): that try fails instead of stalling the queue.
OUTAGE = (OperationalError, InterfaceError)
# A try that ends so was lost with the machinery that ran it (a worker, actor or node that died or is restarting),
# not failed by its motion: it spends none of the motion's attempts (Settings.max_lost_tries).
LOST = (
    ray.exceptions.ActorDiedError,
    ray.exceptions.ActorUnavailableError,
    ray.exceptions.NodeDiedError,
    ray.exceptions.WorkerCrashedError,
    ray.exceptions.LocalRayletDiedError,
    ray.exceptions.ObjectLostError,
)


def _lost(exc: BaseException) -> bool:
    """Lost with the machinery; an actor whose ``__init__`` raised is the stage's own failure (it would raise again)."""
    return isinstance(exc, LOST) and not getattr(exc, "actor_init_failed", False)


@dataclass(frozen=True)
class _Failure:
    error: str
    lost: bool = False


class Acceptor(Protocol):
    """Writes the dataset entry of a motion that passed its last stage, before the acceptance commits."""

    needs: frozenset[str]  # the artifacts it takes into the dataset (some stage must make them)

    def __call__(
        self,
        motion: Motion,
        batch: Batch,
        prompt: Prompt,
        outputs: dict[str, str],
        metrics: dict[str, dict[str, Any]],
        run_id: int,
    ) -> None: ...

    def undo(self, motion_id: int) -> None:
        """Remove an entry whose acceptance did not commit."""

    def reconcile(self, accepted: Mapping[int, int]) -> tuple[list[int], list[int]]:
        """Remove entries the record does not accept; (removed, stale entries to write again)."""

    def flush(self) -> None:
        """Bring derived files (the dataset index) up to date."""


@dataclass
class _InFlight:
    run_id: int
    motion_id: int
    batch_id: int
    stage: str
    ref: ray.ObjectRef | None
    started: float = 0.0  # time.monotonic() at submission


@dataclass(frozen=True)
class DispatcherStatus:
    """What /health reports of a dispatcher working in the same process."""

    name: str
    alive: bool  # a step completed recently
    last_step_s: float  # seconds since the last completed step
    in_flight: int
    unrecorded: int  # finished tries waiting for the database
    database_errors: int  # consecutive steps the database refused


class Dispatcher:
    def __init__(
        self,
        db: Database,
        specs: Sequence[StageSpec],
        artifacts: ArtifactStore,
        settings: Settings,
        acceptor: Acceptor | None = None,
        name: str | None = None,
    ):
        self.pipeline = validate_pipeline([s.stage for s in specs])
        check_contracts(specs, acceptor.needs if acceptor is not None else frozenset())
        self.db = db
        self._lock = db.dispatcher_lock()
        self.specs = {s.stage: s for s in specs}
        self._settings_types = {s.stage: TypeAdapter(s.settings) for s in specs}
        self.deployment = settings.deployment()
        self.runner = StageRunner(list(specs))
        self.artifacts = artifacts
        self.settings = settings
        self.acceptor = acceptor
        self._accepted_since_flush = 0
        self._last_flush = 0.0
        self.name = name or f"dispatcher-{uuid.uuid4().hex[:8]}"
        self.in_flight: dict[ray.ObjectRef, _InFlight] = {}
        self._unrecorded: list[tuple[_InFlight, StageResult | _Failure]] = []  # finished, not yet in the record
        self._last_heartbeat = 0.0
        self._last_reconcile = 0.0
        self._last_step = time.monotonic()
        self._database_errors = 0
        self._stopped = False
        self.log = log.bind(dispatcher=self.name)

    # --- one iteration -------------------------------------------------------------------------
    def step(self, wait_s: float | None = None) -> int:
        """Reconcile if due, start pending motions, fill free slots, wait a little, record results.
        Returns the number of tries recorded. While the database is unreachable the step does nothing
        but keep Ray's finished results for later; the loop carries on."""
        try:
            recorded = self._step(wait_s)
        except OUTAGE as exc:
            self._database_errors += 1
            self.log.warning("database_unavailable", error=type(exc.orig or exc).__name__)
            time.sleep(self.settings.poll_s)
            return 0
        self._database_errors = 0
        self._last_step = time.monotonic()
        return recorded

    def status(self) -> DispatcherStatus:
        idle = time.monotonic() - self._last_step
        # A step takes at most about poll_s plus the time to record a step's results; a minute without one
        # means the loop is stuck or gone.
        alive = not self._stopped and idle < max(60.0, 20 * self.settings.poll_s)
        return DispatcherStatus(
            self.name, alive, idle, len(self.in_flight), len(self._unrecorded), self._database_errors
        )

    def _step(self, wait_s: float | None) -> int:
        self._record_unrecorded()  # results that came in while the database was away, first
        now = time.monotonic()
        if now - self._last_reconcile >= self.settings.reconcile_s:
            self.reconcile()
        self._cancel_abandoned()
        self._enforce_deadlines()
        self._fill()
        recorded = self._collect(self.settings.poll_s if wait_s is None else wait_s)
        self._flush()
        if time.monotonic() - self._last_heartbeat >= self.settings.heartbeat_s:
            self._heartbeat()
        return recorded

    def reconcile(self) -> int:
        """Re-queue tries whose lease ran out. A last-stage try that expired may have left a dataset entry
        (its dispatcher died between the write and the acceptance commit): that entry goes."""
        s = self.settings
        with self.db.session() as session:
            expired = records.expire_leases(
                session, self.pipeline, s.max_lost_tries, s.retry_backoff_s, s.retry_backoff_max_s
            )
        self._last_reconcile = time.monotonic()
        if self.acceptor is not None:
            for motion_id in {m for m, stage in expired if stage == self.pipeline[-1]}:
                self.acceptor.undo(motion_id)
        if expired:
            self.log.info("leases_expired", count=len(expired))
        return len(expired)

    def reconcile_dataset(self) -> tuple[list[int], list[int]]:
        """Make the dataset hold exactly the accepted motions, each as the try that accepted it wrote it
        (at start: a crash between a dataset write and its commit leaves an entry the record disowns)."""
        if self.acceptor is None:
            return [], []
        with self.db.session() as session:
            accepted = records.accepting_runs(session, self.pipeline[-1])
        removed, stale = self.acceptor.reconcile(accepted)
        for motion_id in stale:
            self.acceptor.undo(motion_id)
            with self.db.session() as session:
                self._accept(session, session.get(Motion, motion_id), accepted[motion_id], {})
        if removed or stale:
            self.acceptor.flush()
            self.log.warning("dataset_reconciled", removed=len(removed), rewritten=len(stale))
        return removed, stale

    def _accept(self, session, motion: Motion, run_id: int, last_metrics: dict[str, Any] | None) -> None:
        """Write the dataset entry of ``motion`` as try ``run_id`` accepts it (``last_metrics``: that try's, when
        it is not recorded yet)."""
        outputs = records.stage_inputs(session, motion.id)
        metrics = {r.stage: r.metrics for r in motion.runs if r.state == RunState.SUCCEEDED}
        if last_metrics is not None:
            metrics[self.pipeline[-1].value] = last_metrics
        batch, prompt = session.get(Batch, motion.batch_id), session.get(Prompt, motion.prompt_id)
        self.acceptor(motion, batch, prompt, outputs, metrics, run_id)

    def _fill(self) -> None:
        free = self.settings.max_in_flight - len(self.in_flight)
        if free <= 0:
            return
        with self.db.session() as session:
            records.start_pending(session, self.pipeline, limit=max(free * 2, 16))
        with self.db.session() as session:
            runs = records.claim_runs(session, self.name, free, self.settings.lease_s)
            contexts = [self._context(session, run) for run in runs]
        for run, ctx in zip(runs, contexts, strict=True):
            if isinstance(ctx, str):  # the batch's settings do not parse for this stage: no try can succeed
                self._record_failure(_InFlight(run.id, run.motion_id, run.batch_id, run.stage, None), ctx, final=True)
                continue
            ref = self.runner.submit(ctx)
            self.in_flight[ref] = _InFlight(run.id, run.motion_id, ctx.batch_id, run.stage, ref, time.monotonic())
            self.log.debug("submitted", motion=run.motion_id, stage=run.stage, attempt=run.attempt)

    def _context(self, session, run: StageRun) -> StageContext | str:
        """The try's context, or why the batch's recorded settings cannot run this stage."""
        motion = session.get(Motion, run.motion_id)
        batch = session.get(Batch, motion.batch_id)
        prompt = session.get(Prompt, motion.prompt_id)
        recorded = batch.settings or {}
        spec = self.specs[run.stage]
        try:
            settings = self._settings_types[run.stage].validate_python(recorded.get("stages", {}).get(run.stage, {}))
            gates = TypeAdapter(GateThresholds).validate_python(recorded.get("gates", {}))
            proposal = Proposal.from_details(prompt.text, prompt.details or {})
        except (ValidationError, ValueError) as exc:
            return f"SettingsError: the batch's settings for {run.stage} do not parse: {str(exc).splitlines()[0]}"
        available = records.stage_inputs(session, motion.id)
        return StageContext(
            motion_id=motion.id,
            batch_id=batch.id,
            stage=run.stage,
            attempt=run.attempt,
            proposal=proposal,
            settings=settings,
            inputs={name: key for name, key in available.items() if name in spec.needs},
            artifacts_url=self.artifacts.url,
            output_prefix=run_prefix(motion.id, run.stage, run.attempt),
            makes=spec.makes,
            candidate=motion.candidate,
            robot=recorded.get("robot", "go2"),
            seed=int(recorded.get("seed", 0)),
            gates=gates,
            deployment=self.deployment,
        )

    def _collect(self, wait_s: float) -> int:
        if not self.in_flight:
            if wait_s > 0:
                time.sleep(min(wait_s, 0.05))
            return 0
        ready, _ = ray.wait(list(self.in_flight), num_returns=len(self.in_flight), timeout=wait_s)
        for ref in ready:
            item = self.in_flight.pop(ref)
            self.runner.done(ref)
            try:
                self._unrecorded.append((item, ray.get(ref)))
            except ray.exceptions.TaskCancelledError:
                continue  # its motion was cancelled; the record already says so
            except Exception as exc:
                self._unrecorded.append((item, _Failure(_describe(exc), lost=_lost(exc))))
        self._record_unrecorded()
        return len(ready)

    def _record_unrecorded(self) -> None:
        """Record finished tries in order; while the database is away they wait here (none is lost)."""
        while self._unrecorded:
            item, outcome = self._unrecorded[0]
            try:
                if isinstance(outcome, StageResult):
                    self._record_result(item, outcome)
                else:
                    self._record_failure(item, outcome.error, lost=outcome.lost)
            except OUTAGE:
                raise
            except Exception as exc:  # unrecordable even as a failure: its lease runs out and it is retried
                self.log.error("try_unrecordable", motion=item.motion_id, stage=item.stage, error=type(exc).__name__)
            self._unrecorded.pop(0)

    def _record_failure(self, item: _InFlight, error: str, final: bool = False, lost: bool = False) -> None:
        """Record a failed or ``lost`` try; another follows unless ``final`` or the stage's tries are spent."""
        s = self.settings
        with self.db.session() as session:
            recorded = records.record_failure(
                session,
                self.pipeline,
                item.run_id,
                self.name,
                error,
                1 if final else s.max_lost_tries if lost else s.max_attempts,
                s.retry_backoff_s,
                s.retry_backoff_max_s,
                lost=lost,
            )
        self.log.warning(
            "try_failed",
            motion=item.motion_id,
            stage=item.stage,
            recorded=recorded,
            error=error.splitlines()[0][:200] if error else "",
        )

    def _record_result(self, item: _InFlight, result: StageResult) -> None:
        last_stage = item.stage == self.pipeline[-1]
        accept = last_stage and result.passed and self.acceptor is not None
        try:
            with self.db.session() as session:
                if accept:
                    motion = session.get(Motion, item.motion_id)
                    if motion is None or motion.state != item.stage:
                        return
                    self._accept(session, motion, item.run_id, result.metrics)
                state = records.record_success(
                    session,
                    self.pipeline,
                    item.run_id,
                    self.name,
                    result.passed,
                    {**result.outputs},
                    result.metrics,
                    result.reason,
                    result.worker,
                )
                if accept and state != MotionState.ACCEPTED:
                    raise _Discard()
        except _Discard:
            self.acceptor.undo(item.motion_id)
            return
        except OUTAGE:  # the database is away: undo the dataset write; the result waits to be recorded
            if accept:
                self.acceptor.undo(item.motion_id)
            raise
        except Exception as exc:  # the record refused the data, or a hook failed: undo, this try fails
            if accept:
                self.acceptor.undo(item.motion_id)
            why = (
                f"the record refused this try's result ({type(exc).__name__})" if isinstance(exc, DBAPIError) else None
            )
            self._record_failure(item, why or _describe(exc))
            return
        if state == MotionState.ACCEPTED:
            self._accepted_since_flush += 1
        self.log.debug("recorded", motion=item.motion_id, stage=item.stage, state=str(state))

    def _flush(self, force: bool = False) -> None:
        """Refresh the dataset index after acceptances, at most every few seconds (and at the end)."""
        if self.acceptor is None or not self._accepted_since_flush:
            return
        if force or time.monotonic() - self._last_flush >= FLUSH_EVERY_S:
            self.acceptor.flush()
            self._accepted_since_flush = 0
            self._last_flush = time.monotonic()

    def _heartbeat(self) -> None:
        run_ids = [i.run_id for i in self.in_flight.values()]
        with self.db.session() as session:
            records.renew_leases(session, self.name, run_ids, self.settings.lease_s)
        self._last_heartbeat = time.monotonic()

    def _cancel_abandoned(self) -> None:
        """Stop Ray work whose motion was cancelled (or whose lease another dispatcher took over)."""
        if not self.in_flight:
            return
        run_ids = {i.run_id: ref for ref, i in self.in_flight.items()}
        with self.db.session() as session:
            running = set(
                session.scalars(
                    select(StageRun.id).where(
                        StageRun.id.in_(run_ids), StageRun.state == RunState.RUNNING, StageRun.dispatcher == self.name
                    )
                ).all()
            )
        for run_id, ref in run_ids.items():
            if run_id not in running:
                self.runner.stop(ref)  # Ray work stops now; an actor that was running it is replaced
                self.in_flight.pop(ref, None)

    def _enforce_deadlines(self) -> None:
        """A try that has run ``max_duration_s`` is stopped and fails; its wait to start (behind other tries, or
        for its worker) does not count. Only tries submitted longer ago than their limit are asked about."""
        now = time.monotonic()

        def limit_of(item: _InFlight) -> float:
            return self.specs[item.stage].max_duration_s

        due = [ref for ref, item in self.in_flight.items() if now - item.started > limit_of(item)]
        if due:  # one that finished waits to be collected, not stopped
            finished = set(ray.wait(due, num_returns=len(due), timeout=0)[0])
            due = [ref for ref in due if ref not in finished]
        for ref, ran in self.runner.running_s(due).items():
            item = self.in_flight[ref]
            limit = limit_of(item)
            if ran > limit:
                self.runner.stop(ref)
                del self.in_flight[ref]
                error = f"DeadlineExceeded: {item.stage} ran longer than its {limit:g} s limit"
                self._unrecorded.append((item, _Failure(error)))

    # --- running ---------------------------------------------------------------------------------
    def run(
        self, batch_id: int | None = None, timeout_s: float | None = None, should_stop: Callable[[], bool] | None = None
    ) -> bool:
        """Work until the batch (or all work) is finished; True if it finished."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        self.reconcile()
        self.reconcile_dataset()
        while not self._stopped:
            self.step()
            if not self.in_flight and not self._unrecorded and self._finished(batch_id):
                self._flush(force=True)
                return True
            if should_stop is not None and should_stop():
                break
            if deadline is not None and time.monotonic() > deadline:
                break
        return False

    def _finished(self, batch_id: int | None) -> bool:
        try:
            with self.db.session() as session:
                return records.unfinished(session, batch_id) == 0
        except OUTAGE:
            return False  # cannot tell while the database is away

    def serve(self, stop: threading.Event) -> None:
        """Work on whatever is submitted until `stop` is set (the `unimo serve` loop)."""
        self.reconcile()
        self.reconcile_dataset()
        while not stop.is_set() and not self._stopped:
            self.step()
        self.stop(release=True)

    def stop(self, release: bool = True) -> None:
        """Stop; with release, hand claimed tries back so that another dispatcher can start them now.
        Without it, the tries keep their leases until they expire — as when a dispatcher dies."""
        self._stopped = True
        self._flush(force=True)
        if release and self.in_flight:
            for ref in self.in_flight:
                ray.cancel(ref, force=False)  # the runner's shutdown below ends its actors
            with self.db.session() as session:
                records.release_runs(session, self.name, [i.run_id for i in self.in_flight.values()])
        self.in_flight.clear()
        self.runner.shutdown()
        if self._lock is not None:
            self._lock.close()
            self._lock = None


class _Discard(Exception):
    """The acceptance did not commit (the motion moved meanwhile)."""


def _describe(exc: BaseException) -> str:
    """The stage's own exception on the first line (not Ray's wrapper), then Ray's detail."""
    cause = exc.cause if isinstance(exc, ray.exceptions.RayTaskError) and exc.cause is not None else exc
    lines = str(cause).strip().splitlines()
    head = f"{type(cause).__name__}: {lines[-1] if lines else ''}"
    detail = "".join(traceback.format_exception_only(type(exc), exc)).strip()
    return storable_text(f"{head}\n{detail}"[:4000])
