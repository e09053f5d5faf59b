"""Tries of one actor run together in packs: what a GPU stage does to be more than launch-bound.

Ray runs up to ``max_concurrency`` tries in one actor at once (threads). Each try hands its work to the actor's
``Packer`` and waits: tries that arrive within ``wait_s`` of each other and pack together (the same key) run as
one pack, up to ``size``, and one pack runs at a time per actor; the others wait their turn. With ``size`` 1 a
try runs at once, alone, as if the actor took one try at a time.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Hashable
from dataclasses import dataclass
from typing import Generic, TypeVar

Work = TypeVar("Work")
Result = TypeVar("Result")


@dataclass
class _Slot(Generic[Work, Result]):
    work: Work
    key: Hashable
    done: bool = False
    result: Result | None = None
    error: BaseException | None = None


class Packer(Generic[Work, Result]):
    """``run(works) → results`` (one per work, in order) runs each pack. A result that is an exception is
    raised in its own try alone; an exception ``run`` raises is every try's of that pack."""

    def __init__(self, run: Callable[[list[Work]], list[Result | BaseException]]):
        self._run = run
        self._cv = threading.Condition()
        self._queue: list[_Slot[Work, Result]] = []
        self._running = False
        self.packs = 0  # packs run so far (a figure for tests and logs)

    def submit(self, work: Work, key: Hashable, size: int, wait_s: float) -> Result:
        """Run ``work`` in a pack of works of the same ``key``; blocks until its pack has run."""
        slot: _Slot[Work, Result] = _Slot(work, key)
        deadline = time.monotonic() + wait_s
        with self._cv:
            self._queue.append(slot)
            self._cv.notify_all()
        while True:
            with self._cv:
                while not slot.done and (self._running or (self._waiting(key) < size and time.monotonic() < deadline)):
                    self._cv.wait(timeout=0.05)
                if slot.done:
                    break
                pack = [s for s in self._queue if s.key == key][:size]
                for s in pack:
                    self._queue.remove(s)
                self._running = True
            try:
                results = self._run([s.work for s in pack])
                if len(results) != len(pack):
                    raise RuntimeError(f"a pack of {len(pack)} gave {len(results)} results")
                for s, result in zip(pack, results, strict=True):
                    if isinstance(result, BaseException):
                        s.error = result
                    else:
                        s.result = result
            except BaseException as exc:  # every try of the pack learns what went wrong
                for s in pack:
                    s.error = exc
            finally:
                with self._cv:
                    self._running = False
                    self.packs += 1
                    for s in pack:
                        s.done = True
                    self._cv.notify_all()
        if slot.error is not None:
            raise slot.error
        return slot.result  # type: ignore[return-value]

    def _waiting(self, key: Hashable) -> int:
        return sum(s.key == key for s in self._queue)
