"""``unimo run``: the whole pipeline on this machine — prompts in, a dataset out.

Embedded defaults: SQLite under UNIMO_HOME, Ray on this machine, the built-in proposer, the `sim`
generator, built-in gates and models, tracking on the CPU with a small budget (a GPU when present).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from api.cli.common import api_client, check, err, load_services
from api.cli.control import _read_prompt_file, status
from services import queries
from services.acceptance import DatasetAcceptor
from services.dispatcher import Dispatcher
from services.lifecycle import STAGES
from workers import runtime
from workers.pipeline import default_pipeline

console = Console()

# Small enough for a laptop or CI: half-resolution video, a shorter fit, a few tracking iterations.
QUICK_STAGES = {
    "generating": {"resolution_scale": 0.5},
    "extracting": {"fit_iterations": 120, "contact_iterations": 60},
    "tracking": {"envs": 4, "iterations": 2, "eval_interval": 2},
}


def run(
    prompts: Annotated[int, typer.Option("--prompts", "-n", help="How many prompts the proposer writes")] = 4,
    file: Annotated[
        Path | None, typer.Option("--file", "-f", help="Prompt file (.txt lines or .jsonl) instead")
    ] = None,
    candidates: Annotated[int, typer.Option(help="Candidate motions per prompt")] = 1,
    settings: Annotated[Path | None, typer.Option(help="JSON file of batch settings (gates, stages)")] = None,
    quick: Annotated[bool, typer.Option(help="Tiny stage settings (smoke test: minutes on a laptop)")] = False,
    seed: Annotated[int, typer.Option(help="Seed of the proposer and the generator")] = 0,
    name: Annotated[str, typer.Option(help="Batch name")] = "unimo run",
) -> None:
    """Run the whole pipeline on a batch of prompts and print the gate funnel and the dataset path."""
    services = load_services()
    batch_settings: dict = json.loads(settings.read_text()) if settings else {}
    if quick:
        stages = batch_settings.setdefault("stages", {})
        for stage, values in QUICK_STAGES.items():
            stages[stage] = {**values, **stages.get(stage, {})}
    batch_settings.setdefault("seed", seed)
    body: dict[str, object] = {"name": name, "candidates_per_prompt": candidates, "settings": batch_settings}
    if file is not None:
        body["prompts"] = _read_prompt_file(file)
    else:
        body["propose"] = prompts
    with api_client(None, None) as client:
        batch = check(client.post("/api/v1/batches", json=body))
    batch_id, total = batch["id"], batch["motions"]
    err.print(f"batch {batch_id}: {batch['prompts']} prompts, {total} motions")

    specs = default_pipeline(services.settings.stage_resources)
    runtime.connect(services.settings.ray_address, services.settings.ray_num_cpus)
    acceptor = DatasetAcceptor(services.artifacts, services.dataset)
    dispatcher = Dispatcher(services.db, specs, services.artifacts, services.settings, acceptor=acceptor)
    progress = Progress(
        TextColumn("{task.description:>15}"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[note]}"),
        TimeElapsedColumn(), console=err,
    )  # fmt: skip
    bars = {s.value: progress.add_task(s.value, total=total, note="") for s in STAGES}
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
    status(batch_id=batch_id, as_json=False, server=None, key=None)
    console.print(f"dataset: {services.dataset.root} ({'finished' if finished else 'stopped early'})")
