"""The tracking gate as a GPU actor that packs several motions into one simulator.

Ray runs up to ``max_concurrency`` tries in one actor at once (threads). Tries that arrive within
``pack_wait_s`` of each other are trained together — one TrackingTrainer, one policy per motion,
sharing the device — so many short motions do not each pay for a whole GPU process. One batch trains
at a time per actor; the others wait their turn. With the universal tracker (``TrackingSettings.tracker``)
each policy starts from its weights: a motion it tracks as it is is accepted without training.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from pipeline.devices import resolve_device
from pipeline.motion.formats.native import read_native
from pipeline.tracking.config import TrackingSettings
from pipeline.tracking.feasibility import check_reference
from pipeline.tracking.trainer import TrackingResult, TrackingTrainer
from pipeline.tracking.universal_weights import starting_weights
from workers.contract import Artifact, StageContext, StageResult
from workers.stage_io import StageIO

# What a packed run publishes per motion, by the file name the trainer writes.
_POLICY_FILES = {
    "policy.onnx": Artifact.POLICY_ONNX,
    "policy.json": Artifact.POLICY_JSON,
    "model.pt": Artifact.POLICY_CHECKPOINT,
}


@dataclass
class _Job:
    ctx: StageContext
    io: StageIO
    motion: Any
    done: bool = False
    result: StageResult | None = None
    error: BaseException | None = None

    @property
    def settings(self) -> TrackingSettings:
        return self.ctx.settings

    def packs_with(self, other: _Job) -> bool:
        """Tries trained together share every setting, the gate's criteria, the robot and the seed."""
        a, b = self.ctx, other.ctx
        return (a.settings, a.gates.tracking, a.robot, a.seed) == (b.settings, b.gates.tracking, b.robot, b.seed)


class Track:
    def __init__(self) -> None:
        self.cv = threading.Condition()
        self.queue: list[_Job] = []
        self.training = False
        self.batches = 0  # packed runs so far (a figure for tests and logs)

    def __call__(self, ctx: StageContext) -> StageResult:
        io_ = StageIO(ctx)
        try:
            motion = read_native(io_.fetch(Artifact.MOTION))
            motion = replace(motion, name=f"m{ctx.motion_id:08d}")
            feasible = check_reference(io_.robot, motion, ctx.gates.feasibility)
            if not feasible.passed:  # no policy can perform it: no GPU-second is spent on it
                metrics = {**feasible.scores, "stop": "infeasible", "path": "infeasible"}  # the path: the pre-check
                return StageResult(passed=False, metrics=metrics, reason=feasible.reason)
            job = _Job(ctx, io_, motion)
            pack = job.settings.pack
            deadline = time.monotonic() + job.settings.pack_wait_s
            with self.cv:
                self.queue.append(job)
                self.cv.notify_all()
            while True:
                with self.cv:
                    while not job.done and (self.training or (len(self.queue) < pack and time.monotonic() < deadline)):
                        self.cv.wait(timeout=0.05)
                    if job.done:
                        break
                    batch = [j for j in self.queue if j.packs_with(job)][:pack]
                    for j in batch:
                        self.queue.remove(j)
                    self.training = True
                try:
                    self._train(batch)
                except BaseException as exc:  # every try of the batch learns what went wrong
                    for j in batch:
                        j.error = exc
                finally:
                    with self.cv:
                        self.training = False
                        for j in batch:
                            j.done = True
                        self.cv.notify_all()
            if job.error is not None:
                raise job.error
            assert job.result is not None
            return job.result
        finally:
            io_.__exit__(None, None, None)

    def _train(self, batch: list[_Job]) -> None:
        s = batch[0].settings
        device = resolve_device(s.device)
        robot = batch[0].io.robot
        log_dir = batch[0].io.scratch / "runs"
        first = batch[0].ctx
        motions = [j.motion for j in batch]
        trainer = TrackingTrainer(
            robot, motions, s.env, s.train, device, log_dir, first.seed, first.gates.tracking, starting_weights(s)
        )
        results = trainer.train()
        self.batches += 1
        for job, result in zip(batch, results, strict=True):
            job.result = self._publish(job, result, packed=len(batch), device=device)

    @staticmethod
    def _publish(job: _Job, result: TrackingResult, packed: int, device: str) -> StageResult:
        run: Path = result.checkpoint.parent
        for filename, name in _POLICY_FILES.items():
            job.io.publish(name, run / filename)
        metrics = {**result.metrics(), "packed": packed, "device": device}
        if result.accepted:
            return StageResult(outputs=job.io.outputs, metrics=metrics)
        return StageResult(passed=False, outputs=job.io.outputs, metrics=metrics, reason=result.reason)
