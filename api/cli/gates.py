"""``unimo gates bench``: every gate measured against a labelled corpus of known defects."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from api.cli.common import err, progress_bar
from pipeline.gates.bench.corpus import composition, plan_corpus
from pipeline.gates.bench.report import summarise, table
from pipeline.gates.bench.run import BenchStages, run_corpus
from services.batch_settings import BatchSettings, SettingsError
from services.presets import with_preset
from services.settings import Settings

app = typer.Typer(help="The gates measured against known defects.", no_args_is_help=True)
console = Console()


@app.command("bench")
def bench(
    clips: Annotated[int, typer.Option(min=18, help="Corpus size: three quarters defective, the rest good")] = 340,
    seed: Annotated[int, typer.Option(min=0, help="Same seed, same corpus")] = 0,
    quick: Annotated[bool, typer.Option(help="Judge with the quick preset (half-size video, shorter fit)")] = False,
    workers: Annotated[int, typer.Option(min=1, help="Processes, one clip each at a time")] = 2,
    settings: Annotated[Path | None, typer.Option(help="Batch settings (JSON) to judge with")] = None,
    json_out: Annotated[Path | None, typer.Option("--json", help="Figures and every clip's decisions")] = None,
) -> None:
    """Film a labelled corpus with the sim generator (every defect family, and good clips), run every gate on
    every clip with a batch's settings, and print the confusion, recall per defect and false-reject rate."""
    try:
        given = json.loads(settings.read_text()) if settings else {}
        batch = BatchSettings.model_validate(with_preset("quick" if quick else None, given))
        deployment = Settings().deployment()
        batch = batch.resolved(deployment)
    except (OSError, ValueError, SettingsError) as exc:
        err.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(1) from exc
    if batch.robot != "go2":
        err.print("[red]error:[/red] the defect corpus is made for the built-in go2")
        raise typer.Exit(1)
    s = batch.stages
    stages = BenchStages(s.generating, s.screening, s.extracting, s.geometric_gate, s.alignment_gate, batch.gates)
    per_defect, good = composition(clips)
    corpus = plan_corpus(per_defect, good, seed)
    with progress_bar() as progress:
        task = progress.add_task("filming and judging", total=len(corpus), note="")
        rejected = {"bad": 0, "good": 0}

        def report(outcome) -> None:
            if outcome.first_rejection:
                rejected["good" if outcome.defect is None else "bad"] += 1
            progress.update(task, advance=1, note=f"rejected {rejected['bad']} defective, {rejected['good']} good")

        outcomes = run_corpus(
            corpus, stages, deployment.keypoint_model(s.extracting.model),
            deployment.recogniser_model(s.alignment_gate.recogniser), workers, report,
        )  # fmt: skip
    summary = summarise(outcomes)
    summary["settings"] = {"clips": clips, "seed": seed, "quick": quick, "batch": batch.model_dump(mode="json")}
    console.print(table(summary))
    if json_out is not None:
        json_out.write_text(json.dumps(summary, indent=2))
        console.print(f"wrote {json_out}")
