"""The tracking gate as a GPU actor that packs several motions into one simulator.

Ray runs up to ``max_concurrency`` tries in one actor at once (threads). Tries that arrive within
``pack_wait_s`` of each other are trained together — one TrackingTrainer, one policy per motion,
sharing the device — so many short motions do not each pay for a whole GPU process. One batch trains
at a time per actor; the others wait their turn.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from pipeline.motion.formats.native import read_native
from pipeline.tracking.config import EnvConfig, TrainConfig
from pipeline.tracking.trainer import TrackingResult, TrackingTrainer
from workers.contract import StageContext, StageResult
from workers.stage_io import StageIO


@dataclass
class _Job:
    ctx: StageContext
    io: StageIO
    motion: Any
    done: bool = False
    result: StageResult | None = None
    error: BaseException | None = None
    settings: dict[str, Any] = field(default_factory=dict)


class Track:
    def __init__(self) -> None:
        self.cv = threading.Condition()
        self.queue: list[_Job] = []
        self.training = False
        self.batches = 0  # packed runs so far (a figure for tests and logs)

    def __call__(self, ctx: StageContext) -> StageResult:
        io_ = StageIO(ctx)
        try:
            motion = read_native(io_.fetch("motion"))
            motion = replace(motion, name=f"m{ctx.motion_id:08d}")
            job = _Job(ctx, io_, motion, settings=ctx.settings)
            pack = int(ctx.settings.get("pack", 4))
            wait = float(ctx.settings.get("pack_wait_s", 2.0))
            deadline = time.monotonic() + wait
            with self.cv:
                self.queue.append(job)
                self.cv.notify_all()
            while True:
                with self.cv:
                    while not job.done and (self.training or (len(self.queue) < pack and time.monotonic() < deadline)):
                        self.cv.wait(timeout=0.05)
                    if job.done:
                        break
                    batch = [j for j in self.queue if _compatible(j, job)][:pack]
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
        import torch

        s = batch[0].settings
        device = s.get("device", "cuda" if torch.cuda.is_available() else "cpu")
        envs = int(s.get("envs", 4096 if device == "cuda" else 8))
        train = TrainConfig(
            max_iterations=int(s.get("iterations", 3000 if device == "cuda" else 20)),
            eval_interval=int(s.get("eval_interval", 100)),
            time_budget_s=s.get("time_budget_s"),
        )
        robot = batch[0].io.robot
        log_dir = batch[0].io.scratch / "runs"
        trainer = TrackingTrainer(
            robot, [j.motion for j in batch], EnvConfig(num_envs=envs * len(batch)), train, device, log_dir,
            seed=int(s.get("seed", 0)),
        )  # fmt: skip
        results = trainer.train()
        self.batches += 1
        for job, result in zip(batch, results, strict=True):
            job.result = self._publish(job, result, packed=len(batch))

    @staticmethod
    def _publish(job: _Job, result: TrackingResult, packed: int) -> StageResult:
        run: Path = result.checkpoint.parent
        for name in ("policy.onnx", "policy.json", "model.pt"):
            job.io.publish(name.replace(".", "_"), run / name)
        e = result.evaluation
        metrics = {**e.metrics(), "iterations": result.iterations, "train_seconds": result.seconds, "packed": packed}
        if result.success:
            return StageResult(outputs=job.io.outputs, metrics=metrics)
        length = job.motion.num_frames - 1
        reason = (
            f"the tracking policy fell after {e.steps} of {length} steps ({result.iterations} iterations; "
            f"MPJPE {e.mpjpe_deg:.1f}°)"
        )
        return StageResult(passed=False, outputs=job.io.outputs, metrics=metrics, reason=reason)


def _compatible(a: _Job, b: _Job) -> bool:
    """Tries packed together share the env and training settings."""
    keys = ("device", "envs", "iterations", "eval_interval", "time_budget_s", "robot")
    return all(a.settings.get(k) == b.settings.get(k) for k in keys)
