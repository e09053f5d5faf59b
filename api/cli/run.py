"""``unimo run``: the whole pipeline on this machine — prompts in, a dataset out.

Embedded defaults: SQLite under UNIMO_HOME, Ray on this machine, the built-in proposer, the `sim`
generator, built-in gates and models; tracking on the GPU when there is one, else the ``cpu`` preset.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Annotated

import torch
import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from api.cli.common import api_client, check, err
from api.cli.control import read_prompt_file, show_status, upload_local_videos
from services import queries
from services.engine import build_engine

console = Console()


def run(
    prompts: Annotated[int, typer.Option("--prompts", "-n", help="How many prompts the proposer writes")] = 4,
    file: Annotated[
        Path | None,
        typer.Option("--file", "-f", help='Prompt file (.txt lines, or .jsonl whose prompts may bring a "video")'),
    ] = None,
    candidates: Annotated[int, typer.Option(help="Candidate motions per prompt")] = 1,
    settings: Annotated[Path | None, typer.Option(help="JSON file of batch settings (gates, stages)")] = None,
    quick: Annotated[bool, typer.Option(help="The quick preset: a smoke test in minutes on a laptop")] = False,
    seed: Annotated[int, typer.Option(help="Seed of the proposer and the generator")] = 0,
    name: Annotated[str, typer.Option(help="Batch name")] = "unimo run",
) -> None:
    """Run the whole pipeline on a batch of prompts and print the gate funnel and the dataset path."""
    engine = build_engine()
    services = engine.services
    batch_settings: dict = json.loads(settings.read_text()) if settings else {}
    batch_settings.setdefault("seed", seed)
    preset = "quick" if quick else (None if torch.cuda.is_available() else "cpu")
    body: dict[str, object] = {
        "name": name, "candidates_per_prompt": candidates, "settings": batch_settings, "preset": preset,
    }  # fmt: skip
    if file is not None:
        body["prompts"] = read_prompt_file(file)
    else:
        body["propose"] = prompts
    with api_client(None, None, services) as client:
        if isinstance(body.get("prompts"), list):  # a .jsonl prompt may bring a local clip
            upload_local_videos(client, body["prompts"])
        batch = check(client.post("/api/v1/batches", json=body))
    batch_id, total = batch["id"], batch["motions"]
    note = f", preset {preset}" + (" (no GPU here)" if preset == "cpu" else "") if preset else ""
    err.print(f"batch {batch_id}: {batch['prompts']} prompts, {total} motions{note}")

    dispatcher = engine.dispatcher()
    progress = Progress(
        TextColumn("{task.description:>15}"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[note]}"),
        TimeElapsedColumn(), console=err,
    )  # fmt: skip
    bars = {stage: progress.add_task(stage, total=total, note="") for stage in engine.stages}  # this pipeline's
    last = 0.0

    def update(force: bool = False) -> bool:
        nonlocal last
        if not force and time.monotonic() - last < 1.0:
            return False
        last = time.monotonic()
        with services.db.session() as session:
            rows = {row.stage: row for row in queries.stats(session, batch_id).funnel}
        for stage, task in bars.items():
            row = rows.get(stage)
            if row is None:
                continue
            done = row.passed + row.rejected + row.failed
            progress.update(
                task, completed=done, total=max(row.entered, 1),
                note=f"passed {row.passed}, rejected {row.rejected}, failed {row.failed}",
            )  # fmt: skip
        return False

    try:
        with progress:
            finished = dispatcher.run(batch_id, should_stop=update)
            update(force=True)  # the bars' last frame shows the final counts
    except KeyboardInterrupt:
        dispatcher.stop(release=True)
        err.print(
            "[yellow]interrupted:[/yellow] the batch keeps its state; `unimo run` again or `unimo serve` resumes it"
        )
        raise typer.Exit(130) from None
    else:
        dispatcher.stop(release=True)
    with api_client(None, None, services) as client:
        show_status(client, batch_id, as_json=False)
    console.print(f"dataset: {services.dataset.root} ({'finished' if finished else 'stopped early'})")
