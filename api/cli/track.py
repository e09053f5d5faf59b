"""``unimo track``: the tracking gate on motion files — feasibility, training to criterion, the verdict."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Annotated

import typer
from pydantic import ValidationError
from rich.console import Console
from rich.table import Table

import pipeline  # noqa: F401  (picks the GL backend before mujoco loads)
from api.cli.common import err, progress_bar
from pipeline.devices import resolve_device
from pipeline.motion.formats import read_motions
from pipeline.motion.motion import MotionError
from pipeline.robot.model import load_robot
from pipeline.tracking.criteria import ERRORS, LABELS
from pipeline.tracking.feasibility import check_reference
from pipeline.tracking.trainer import TrackingTrainer
from pipeline.tracking.universal_weights import starting_weights
from services.batch_settings import BatchSettings

console = Console()


def track(
    motions: Annotated[
        list[Path], typer.Argument(help="Motion files (npz, BeyondMimic, pkl, AMP json); packed on one device")
    ],
    settings: Annotated[
        Path | None, typer.Option(help="Batch settings JSON: stages.tracking (env, train, device) and gates")
    ] = None,
    envs: Annotated[int | None, typer.Option(help="Parallel envs per motion (default: the settings')")] = None,
    iterations: Annotated[int | None, typer.Option(help="Iteration budget (default: the settings')")] = None,
    device: Annotated[str | None, typer.Option(help="auto, cpu or cuda (default: the settings')")] = None,
    out: Annotated[Path, typer.Option("-o", "--out", help="Run directory: TensorBoard logs, checkpoints, ONNX")] = Path(
        "runs/tracking"
    ),
    seed: int = 0,
) -> None:
    """Judge motions as the tracking gate does: a reference the robot can do, and a PPO policy per motion
    (mujoco-warp + rsl-rl-lib) trained until it meets the gate's criteria, plateaus or spends the budget."""
    try:
        batch = BatchSettings.model_validate(json.loads(settings.read_text()) if settings else {})
    except (ValidationError, ValueError) as exc:
        err.print(f"[red]error:[/red] {settings}: {exc}")
        raise typer.Exit(2) from exc
    s = batch.stages.tracking
    env = replace(s.env, envs_per_motion=envs) if envs else s.env
    train = replace(s.train, max_iterations=iterations) if iterations else s.train
    robot = load_robot("go2")
    loaded = []
    try:
        for path in motions:
            loaded.extend(read_motions(path))
    except (MotionError, ValueError, OSError) as exc:
        err.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(1) from exc
    loaded = [m if m.name else replace(m, name=f"motion{i}") for i, m in enumerate(loaded)]
    rows: list[dict] = []
    feasible = []
    for m in loaded:
        check = check_reference(robot, m, batch.gates.feasibility)
        if check.passed:
            feasible.append(m)
        else:
            rows.append({"name": m.name, "accepted": False, "stop": "infeasible", "reason": check.reason})
    if feasible:
        trainer = TrackingTrainer(
            robot, feasible, env, train, resolve_device(device or s.device), out, seed, batch.gates.tracking,
            starting_weights(s),
        )  # fmt: skip
        with progress_bar() as progress:
            task = progress.add_task("tracking", total=train.max_iterations, note="")

            def update(it: int, total: int, results) -> None:
                done = sum(r.stop == "accepted" for r in results)
                progress.update(task, completed=it, note=f"{done} of {len(results)} accepted")

            results = trainer.train(update)
        rows += [{"name": r.name, **r.metrics(), "reason": r.reason} for r in results]
    errors = [f"{LABELS[k][0]}{LABELS[k][1]}" for k in ERRORS]
    table = Table("motion", "accepted", "stop", "path", "iterations", *errors, "why not")
    for row in rows:
        fig = (f"{row[k]:.1f}" if isinstance(row.get(k), float) else "—" for k in ERRORS)
        table.add_row(
            row["name"], "yes" if row["accepted"] else "no", row["stop"], row.get("path", "—"),
            str(row.get("iterations", 0)), *fig, row["reason"],
        )  # fmt: skip
    console.print(table)
    out.mkdir(parents=True, exist_ok=True)
    (out / "tracking.json").write_text(json.dumps(rows, indent=2, default=str))
    console.print(
        f"logs, checkpoints and ONNX policies under {out} (tensorboard --logdir {out}); {out / 'tracking.json'}"
    )
