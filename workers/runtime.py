"""Ray shells around stage callables: tasks for functions, actor pools for classes."""

from __future__ import annotations

import os
import secrets
import socket
import time
from pathlib import Path
from typing import Any

import ray
from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

from pipeline.private_files import write_private
from workers.contract import StageContext, StageResult, StageSpec

BOARD_TIMEOUT_S = 10.0  # a dispatcher step waits at most this long to hear which tries are running


def connect(address: str = "", num_cpus: int | None = None, token_path: Path | None = None) -> None:
    """Join a Ray cluster by address (its own token authentication applies: RAY_AUTH_TOKEN[_PATH]), or start
    Ray on this machine; no-op when already connected.

    Ray's gRPC servers listen on every interface and Ray 2.61 has no setting to bind them to loopback, so the
    embedded instance runs with Ray's token authentication: a random token in ``token_path`` (mode 600) that
    only this service's processes read. Without it, anyone who reaches a port could run code as the service.
    """
    if ray.is_initialized():
        return
    if address:
        ray.init(address=address, log_to_driver=False)
        return
    if token_path is not None and "RAY_AUTH_MODE" not in os.environ:
        os.environ["RAY_AUTH_MODE"] = "token"  # workers inherit it, and the token's path
        os.environ["RAY_AUTH_TOKEN_PATH"] = str(_private_token(token_path.resolve()))
    ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False, _node_ip_address="127.0.0.1")


def _private_token(path: Path) -> Path:
    """A random token in a file only its owner can read, made once."""
    return path if path.exists() else write_private(path, secrets.token_hex(32))


def _identity() -> str:
    node = ray.get_runtime_context().get_node_id()[:8] if ray.is_initialized() else "local"
    return f"{socket.gethostname()}:{os.getpid()}:{node}"


def _finish(result: Any) -> StageResult:
    if not isinstance(result, StageResult):
        raise TypeError(f"stage returned {type(result).__name__}, expected StageResult")
    result.worker = _identity()
    return result


@ray.remote(num_cpus=0)
class StartBoard:
    """When each try began to run, by its task id and this actor's clock: a try's time limit counts its run,
    not its wait for a free worker or actor slot (nor its worker's start)."""

    def __init__(self) -> None:
        self._started: dict[str, float] = {}

    def started(self, key: str) -> None:
        self._started.setdefault(key, time.monotonic())

    def running_s(self, keys: list[str]) -> dict[str, float]:
        """Seconds each of ``keys`` has run; a try not started yet is absent."""
        now = time.monotonic()
        return {k: now - self._started[k] for k in keys if k in self._started}

    def forget(self, keys: list[str]) -> None:
        for key in keys:
            self._started.pop(key, None)


def _begin(board: Any) -> None:
    board.started.remote(ray.get_runtime_context().get_task_id())


@ray.remote(max_retries=0)  # retries belong to the dispatcher, which records every try
def _run_task(fn: Any, ctx: StageContext, board: Any) -> StageResult:
    _begin(board)
    return _finish(fn(ctx))


@ray.remote(max_restarts=-1, max_task_retries=0)
class StageActor:
    """Builds the stage object once (e.g. loads a model onto its GPU), then runs tries."""

    def __init__(self, cls: type):
        self.stage = cls()

    def run(self, ctx: StageContext, board: Any) -> StageResult:
        _begin(board)
        return _finish(self.stage(ctx))


class StageRunner:
    """Submits tries of every stage of a pipeline; owns the actor pools."""

    def __init__(self, specs: list[StageSpec]):
        self.specs = {s.stage: s for s in specs}
        self._pools: dict[str, list[Any]] = {}
        self._next: dict[str, int] = {}
        self._actor_of: dict[ray.ObjectRef, Any] = {}  # an actor try's ref → the actor running it
        self._board: Any = None

    def _start_board(self) -> Any:
        if self._board is None:  # on this node: it lives and dies with the dispatcher that reads it
            here = NodeAffinitySchedulingStrategy(ray.get_runtime_context().get_node_id(), soft=False)
            self._board = StartBoard.options(scheduling_strategy=here).remote()
            ray.get(self._board.__ray_ready__.remote())  # once up, it answers within BOARD_TIMEOUT_S
        return self._board

    def _pool(self, spec: StageSpec) -> list[Any]:
        if spec.stage not in self._pools:
            self._pools[spec.stage] = [self._new_actor(spec) for _ in range(spec.actors)]
            self._next[spec.stage] = 0
        return self._pools[spec.stage]

    @staticmethod
    def _new_actor(spec: StageSpec) -> Any:
        options: dict[str, Any] = {
            "num_cpus": spec.num_cpus,
            "num_gpus": spec.num_gpus,
            "max_concurrency": spec.max_concurrency,
        }
        if spec.resources:
            options["resources"] = spec.resources
        return StageActor.options(**options).remote(spec.fn)

    def submit(self, ctx: StageContext) -> ray.ObjectRef:
        spec = self.specs[ctx.stage]
        if spec.is_actor:
            pool = self._pool(spec)
            actor = pool[self._next[spec.stage] % len(pool)]
            self._next[spec.stage] += 1
            ref = actor.run.remote(ctx, self._start_board())
            self._actor_of[ref] = actor
            return ref
        options: dict[str, Any] = {"num_cpus": spec.num_cpus, "num_gpus": spec.num_gpus}
        if spec.resources:
            options["resources"] = spec.resources
        return _run_task.options(**options).remote(spec.fn, ctx, self._start_board())

    def running_s(self, refs: list[ray.ObjectRef]) -> dict[ray.ObjectRef, float]:
        """Seconds each of ``refs`` has run so far; a try still waiting to start is absent, and so is every try
        while the board does not answer (a time limit is then enforced at a later step)."""
        return self._ask(refs) or {}

    def _ask(self, refs: list[ray.ObjectRef]) -> dict[ray.ObjectRef, float] | None:
        if not refs or self._board is None:
            return {}
        keys = {ref.task_id().hex(): ref for ref in refs}
        try:
            running = ray.get(self._board.running_s.remote(list(keys)), timeout=BOARD_TIMEOUT_S)
        except (ray.exceptions.GetTimeoutError, ray.exceptions.RayActorError):
            return None
        return {keys[k]: s for k, s in running.items()}

    def done(self, ref: ray.ObjectRef) -> None:
        """Forget a finished try."""
        self._actor_of.pop(ref, None)
        if self._board is not None:
            self._board.forget.remote([ref.task_id().hex()])

    def stop(self, ref: ray.ObjectRef) -> None:
        """Stop a try now: a task's worker process is killed. An actor's try still queued is cancelled there;
        one running, since a running actor method cannot be interrupted, has its actor killed and replaced by a
        fresh one (its model loads again), and the actor's other tries are lost and retried (spending no attempt).

        Replaced rather than restarted in place: Ray fails at once a try sent to a restarting actor (which
        would spend the try's lost tries while the model loads), but holds a try sent to an actor still being
        created until it is ready."""
        actor = self._actor_of.pop(ref, None)
        running = self._ask([ref]) if actor is not None else {}
        started = running is None or ref in running  # unknown: as if it were running
        self.done(ref)
        if actor is None:
            ray.cancel(ref, force=True)
            return
        ray.cancel(ref)  # a try still queued in the actor never starts
        if not started:
            return
        ray.kill(actor, no_restart=True)
        for stage, pool in self._pools.items():
            if actor in pool:
                pool[pool.index(actor)] = self._new_actor(self.specs[stage])

    def shutdown(self) -> None:
        for pool in self._pools.values():
            for actor in pool:
                ray.kill(actor)
        if self._board is not None:
            ray.kill(self._board)
            self._board = None
        self._pools.clear()
        self._actor_of.clear()
