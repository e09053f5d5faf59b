"""Turning an accepted motion into a dataset entry: the dispatcher's accept hook."""

from __future__ import annotations

import io
from collections.abc import Mapping
from typing import Any

from pipeline.motion.formats.native import read_native
from pipeline.motion.resample import resample
from services.dataset import DatasetStore
from services.lifecycle import MotionState
from services.models import Batch, Motion, Prompt
from workers.artifacts import ArtifactStore
from workers.contract import Artifact


class DatasetAcceptor:
    """Copies the final motion artifact into the dataset at the dataset's rate, with the batch's robot, the
    prompt, its annotations and every stage's metrics in the index row. The description is what the alignment
    gate recognised (the prompt's own is kept as ``prompt_description``)."""

    needs = frozenset({Artifact.MOTION})

    def __init__(self, artifacts: ArtifactStore, dataset: DatasetStore):
        self.artifacts, self.dataset = artifacts, dataset

    def __call__(
        self,
        motion: Motion,
        batch: Batch,
        prompt: Prompt,
        outputs: dict[str, str],
        metrics: dict[str, Any],
        run_id: int,
    ) -> None:
        """Write the entry of ``motion``, accepted by the try ``run_id`` (of its last stage)."""
        trajectory = read_native(io.BytesIO(self.artifacts.get_bytes(outputs[Artifact.MOTION])))
        trajectory = resample(trajectory, self.dataset.fps)
        details = prompt.details or {}
        robot = (batch.settings or {}).get("robot", "go2")
        # What was seen, where the alignment gate recognised it; what was asked stays beside it.
        seen = (metrics.get(MotionState.ALIGNMENT_GATE) or {}).get("recognised_description")
        description = seen or details.get("description")
        annotated = trajectory.with_meta(
            robot=robot,
            prompt=prompt.text,
            instruction=details.get("instruction"),
            description=description,
            prompt_description=details.get("description"),
            motion_id=motion.id,
            batch_id=motion.batch_id,
            candidate=motion.candidate,
        )
        row = {
            "run_id": run_id,
            "robot": robot,
            "batch_id": motion.batch_id,
            "prompt_id": motion.prompt_id,
            "candidate": motion.candidate,
            "prompt": prompt.text,
            "instruction": details.get("instruction"),
            "description": description,
            "prompt_description": details.get("description"),
            "frames": annotated.num_frames,
            "duration": annotated.duration,
            "metrics": metrics,
            "artifacts": {k: v for k, v in outputs.items() if k != Artifact.MOTION},
        }
        self.dataset.write(motion.id, annotated, row)

    def undo(self, motion_id: int) -> None:
        self.dataset.remove(motion_id)

    def reconcile(self, accepted: Mapping[int, int]) -> tuple[list[int], list[int]]:
        """Bring the dataset in line with the record (``accepted``: motion id → the run that accepted it):
        entries of motions that are not accepted are removed; returns (removed, stale), stale being accepted
        motions whose entry is missing or was written by another try (a crash before its acceptance
        committed) — the caller writes those again."""
        removed = self.dataset.prune(accepted)
        written = self.dataset.run_ids()
        stale = sorted(m for m, run in accepted.items() if written.get(m) != run)
        return removed, stale

    def flush(self) -> None:
        self.dataset.refresh_index()
