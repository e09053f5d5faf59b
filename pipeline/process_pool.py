"""Work spread over spawned processes, each holding one worker object made once (models loaded once a process).

Spawned, not forked: mujoco's GL context and torch do not survive a fork. Each process runs torch on one
thread (one process a core).
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import torch

_WORKER: Callable[[Any], Any] | None = None


def _start(make: Callable[..., Callable[[Any], Any]], args: tuple) -> None:
    global _WORKER
    torch.set_num_threads(1)
    _WORKER = make(*args)


def _call(item: Any) -> Any:
    assert _WORKER is not None
    return _WORKER(item)


def map_in_processes(
    make: Callable[..., Callable[[Any], Any]], args: tuple, items: Iterable[Any], workers: int
) -> Iterator[Any]:
    """``make(*args)`` (a module-level function: it travels by name) in each of ``workers`` processes, then every
    item through what it returned, yielded in the order given whatever order they finish in. One worker is this
    process: nothing to spawn or to load twice."""
    if workers == 1:
        yield from map(make(*args), items)
        return
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(workers, mp_context=context, initializer=_start, initargs=(make, args)) as pool:
        yield from pool.map(_call, items)
