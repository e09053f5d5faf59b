"""``unimo tracker train``: the universal tracking policy, trained resumably on our own choreographed corpus."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from pydantic import ValidationError
from rich.console import Console

import pipeline  # noqa: F401  (picks the GL backend before mujoco loads)
from api.cli.common import err, progress_bar
from pipeline.devices import resolve_device
from pipeline.robot.model import load_robot
from pipeline.tracking.config import UNIVERSAL_WEIGHTS
from pipeline.tracking.universal import UniversalSettings, train_universal

app = typer.Typer(help="The universal tracking policy.", no_args_is_help=True)
console = Console()


@app.command("train")
def train(
    settings: Annotated[Path | None, typer.Option(help="UniversalSettings JSON (corpus, held_out, env, ppo…)")] = None,
    programs: Annotated[int | None, typer.Option(help="Corpus programs (default: the settings')")] = None,
    worlds: Annotated[int | None, typer.Option(help="Parallel worlds (default: the settings')")] = None,
    iterations: Annotated[int | None, typer.Option(help="PPO iterations of the whole run")] = None,
    minutes: Annotated[float | None, typer.Option(help="This call's share of the run (then resume)")] = None,
    state: Annotated[Path, typer.Option(help="Training state: resumed from if present, written as it goes")] = Path(
        "runs/universal/state.pt"
    ),
    out: Annotated[
        Path, typer.Option("-o", "--out", help="The gate's weights, written at the end of each call")
    ] = UNIVERSAL_WEIGHTS,
    device: Annotated[str, typer.Option(help="auto, cpu or cuda")] = "auto",
    workers: Annotated[int, typer.Option(min=1, help="Processes choreographing the corpus")] = 1,
    curve: Annotated[Path | None, typer.Option(help="Write the evaluation curve here (JSON)")] = None,
) -> None:
    """Train one policy on thousands of choreographed programs, judged zero-shot on held-out ones by the gate's
    criteria. Call again with the same settings and ``--state`` to go on; the weights are exported when the
    iterations are done."""
    try:
        s = UniversalSettings.load(settings, programs, worlds, iterations)
    except (ValidationError, ValueError, OSError) as exc:
        err.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(2) from exc
    with progress_bar() as progress:
        task = progress.add_task("training", total=s.iterations, note="")

        def report(it: int, total: int, point: dict | None) -> None:
            progress.update(task, completed=it)
            if point is not None:
                figures = {k: round(v, 3) for k, v in point.items() if isinstance(v, float)}
                console.print(f"iteration {it}: {figures}")

        run = train_universal(
            load_robot("go2"),
            s,
            state,
            out,
            minutes,
            resolve_device(device),
            workers,
            console.print,
            report,
            state.parent,
        )  # the corpus is kept beside the state, for the run's next call
    if curve is not None:
        curve.write_text(json.dumps(run.curve, indent=2))
    t = run.trainer
    state_of = "done" if run.done else f"stopped at iteration {t.iteration} of {s.iterations} (resume from {state})"
    console.print(f"{state_of}; {t.seconds:.0f} s of training; weights {run.weights}")
