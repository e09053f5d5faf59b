"""Ray shells around stage callables: tasks for functions, actor pools for classes."""

from __future__ import annotations

import os
import socket
from typing import Any

import ray

from workers.contract import StageContext, StageResult, StageSpec


def connect(address: str = "", num_cpus: int | None = None) -> None:
    """Join a Ray cluster by address, or start Ray on this machine; no-op when already connected."""
    if ray.is_initialized():
        return
    if address:
        ray.init(address=address, log_to_driver=False)
    else:
        ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)


def _identity() -> str:
    node = ray.get_runtime_context().get_node_id()[:8] if ray.is_initialized() else "local"
    return f"{socket.gethostname()}:{os.getpid()}:{node}"


def _finish(result: Any) -> StageResult:
    if not isinstance(result, StageResult):
        raise TypeError(f"stage returned {type(result).__name__}, expected StageResult")
    result.worker = _identity()
    return result


@ray.remote(max_retries=0)  # retries belong to the dispatcher, which records every try
def _run_task(fn: Any, ctx: StageContext) -> StageResult:
    return _finish(fn(ctx))


@ray.remote(max_restarts=-1, max_task_retries=0)
class StageActor:
    """Builds the stage object once (e.g. loads a model onto its GPU), then runs tries."""

    def __init__(self, cls: type):
        self.stage = cls()

    def run(self, ctx: StageContext) -> StageResult:
        return _finish(self.stage(ctx))


class StageRunner:
    """Submits tries of every stage of a pipeline; owns the actor pools."""

    def __init__(self, specs: list[StageSpec]):
        self.specs = {s.stage: s for s in specs}
        self._pools: dict[str, list[Any]] = {}
        self._next: dict[str, int] = {}

    def _pool(self, spec: StageSpec) -> list[Any]:
        if spec.stage not in self._pools:
            options: dict[str, Any] = {
                "num_cpus": spec.num_cpus,
                "num_gpus": spec.num_gpus,
                "max_concurrency": spec.max_concurrency,
            }
            if spec.resources:
                options["resources"] = spec.resources
            self._pools[spec.stage] = [StageActor.options(**options).remote(spec.fn) for _ in range(spec.actors)]
            self._next[spec.stage] = 0
        return self._pools[spec.stage]

    def submit(self, ctx: StageContext) -> ray.ObjectRef:
        spec = self.specs[ctx.stage]
        if spec.is_actor:
            pool = self._pool(spec)
            actor = pool[self._next[spec.stage] % len(pool)]
            self._next[spec.stage] += 1
            return actor.run.remote(ctx)
        options: dict[str, Any] = {"num_cpus": spec.num_cpus, "num_gpus": spec.num_gpus}
        if spec.resources:
            options["resources"] = spec.resources
        return _run_task.options(**options).remote(spec.fn, ctx)

    def shutdown(self) -> None:
        for pool in self._pools.values():
            for actor in pool:
                ray.kill(actor)
        self._pools.clear()
