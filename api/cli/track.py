"""``unimo track``: train tracking policies for motion files and report the tracking gate."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import torch
import typer
from rich.console import Console
from rich.table import Table

import pipeline  # noqa: F401  (picks the GL backend before mujoco loads)
from api.cli.common import err, progress_bar
from pipeline.motion.formats import read_motions
from pipeline.motion.motion import MotionError
from pipeline.robot.model import load_robot
from pipeline.tracking.config import EnvConfig, TrainConfig
from pipeline.tracking.trainer import TrackingTrainer

console = Console()


def track(
    motions: Annotated[
        list[Path], typer.Argument(help="Motion files (npz, BeyondMimic, pkl, AMP json); packed on one device")
    ],
    envs: Annotated[int, typer.Option(help="Parallel envs per motion")] = 4096,
    iterations: Annotated[int, typer.Option(help="Iteration budget (stops early on steady success)")] = 3000,
    eval_interval: Annotated[int, typer.Option(help="Iterations between evaluations")] = 100,
    device: Annotated[str, typer.Option(help="cuda or cpu")] = "cuda" if torch.cuda.is_available() else "cpu",
    out: Annotated[Path, typer.Option("-o", "--out", help="Run directory: TensorBoard logs, checkpoints, ONNX")] = Path(
        "runs/tracking"
    ),
    seed: int = 0,
) -> None:
    """Train one PPO tracking policy per motion (mujoco-warp + rsl-rl-lib) and print the gate's verdict."""
    robot = load_robot("go2")
    loaded = []
    try:
        for path in motions:
            loaded.extend(read_motions(path))
    except (MotionError, ValueError, OSError) as exc:
        err.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(1) from exc
    for i, m in enumerate(loaded):
        if not m.name:
            loaded[i] = m.__class__(m.states, m.fps, name=f"motion{i}", meta=m.meta)
    trainer = TrackingTrainer(
        robot,
        loaded,
        EnvConfig(num_envs=envs * len(loaded)),
        TrainConfig(max_iterations=iterations, eval_interval=eval_interval),
        device=device,
        log_dir=out,
        seed=seed,
    )
    with progress_bar() as progress:
        task = progress.add_task("tracking", total=iterations, note="")

        def update(it: int, total: int, results) -> None:
            rewards = ", ".join(f"{r.mean_reward[-1]:.3f}" for r in results if r.mean_reward)
            progress.update(task, completed=it, note=f"reward/step {rewards}")

        results = trainer.train(update)
    table = Table("motion", "success", "iterations", "MPJPE °", "MBPE mm", "MRPE cm", "MROE °", "minutes")
    for r in results:
        e = r.evaluation
        table.add_row(
            r.name, "yes" if r.success else "no", str(r.iterations), f"{e.mpjpe_deg:.2f}", f"{e.mbpe_mm:.1f}",
            f"{e.mrpe_cm:.2f}", f"{e.mroe_deg:.2f}", f"{r.seconds / 60:.1f}",
        )  # fmt: skip
    console.print(table)
    summary = [{"name": r.name, "iterations": r.iterations, **r.evaluation.metrics()} for r in results]
    (out / "tracking.json").write_text(json.dumps(summary, indent=2))
    console.print(f"logs, checkpoints and ONNX policies under {out} (tensorboard --logdir {out})")
