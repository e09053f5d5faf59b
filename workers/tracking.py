"""The tracking gate as a GPU actor that packs several motions into one simulator.

Tries that arrive together (``TrackingSettings.pack``, ``pack_wait_s``; ``workers.packing``) are trained
together — one TrackingTrainer, one policy per motion, sharing the device — so many short motions do not each
pay for a whole GPU process. With the universal tracker (``TrackingSettings.tracker``) each policy starts from
its weights: a motion it tracks as it is is accepted without training.
"""

from __future__ import annotations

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
from workers.packing import Packer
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

    @property
    def settings(self) -> TrackingSettings:
        return self.ctx.settings

    @property
    def pack_key(self) -> tuple:
        """Tries trained together share every setting, the gate's criteria, the robot and the seed."""
        c = self.ctx
        return (c.settings, c.gates.tracking, c.robot, c.seed)


class Track:
    def __init__(self) -> None:
        self.packer: Packer[_Job, StageResult] = Packer(self._train)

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
            return self.packer.submit(job, job.pack_key, job.settings.pack, job.settings.pack_wait_s)
        finally:
            io_.__exit__(None, None, None)

    def _train(self, batch: list[_Job]) -> list[StageResult]:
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
        return [self._publish(job, result, len(batch), device) for job, result in zip(batch, results, strict=True)]

    @staticmethod
    def _publish(job: _Job, result: TrackingResult, packed: int, device: str) -> StageResult:
        run: Path = result.checkpoint.parent
        for filename, name in _POLICY_FILES.items():
            job.io.publish(name, run / filename)
        metrics = {**result.metrics(), "packed": packed, "device": device}
        if result.accepted:
            return StageResult(outputs=job.io.outputs, metrics=metrics)
        return StageResult(passed=False, outputs=job.io.outputs, metrics=metrics, reason=result.reason)
