"""``unimo prompts propose``, ``unimo generate`` and ``unimo generate-finetune-set``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from api.cli.common import err, progress_bar
from pipeline.generation.backend import SimGenerator, canonical_reference
from pipeline.generation.choreography import ChoreographyError
from pipeline.generation.finetune_set import export_finetune_set
from pipeline.identity.finetune import FinetuneConfig
from pipeline.prompts.grammar import GrammarProposer
from pipeline.prompts.proposal import ProposalError, parse_prompt
from pipeline.robot.model import load_robot
from services.container import proposer_backend
from services.settings import Settings

prompts_app = typer.Typer(help="Motion prompts.", no_args_is_help=True)
console = Console()


@prompts_app.command("propose")
def propose(
    n: Annotated[int, typer.Option("-n", help="How many prompts")] = 20,
    seed: Annotated[int, typer.Option(help="Same seed, same prompts")] = 0,
    backend: Annotated[
        str, typer.Option(help="grammar (built in) or openai (the UNIMO_PROPOSER_ENDPOINT of UNIMO_ENDPOINTS)")
    ] = "grammar",
    as_json: Annotated[bool, typer.Option("--json", help="JSON lines (the format `unimo submit -f` reads)")] = False,
) -> None:
    """Propose motion prompts: structured generation prompt, description and spoken instruction."""
    if backend not in ("grammar", "openai"):
        raise typer.BadParameter("grammar or openai", param_hint="--backend")
    try:
        proposals = proposer_backend(Settings(proposer=backend)).propose(n, seed)
    except (ProposalError, LookupError) as exc:
        err.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(1) from exc
    if as_json:
        for p in proposals:
            console.print_json(json.dumps({"text": p.text, **p.details()}), indent=None)
        return
    table = Table("#", "prompt", "instruction", title=f"{n} prompts (seed {seed})", show_lines=False)
    for i, p in enumerate(proposals):
        table.add_row(str(i), p.text, p.instruction)
    console.print(table)


def generate(
    prompt: Annotated[str, typer.Argument(help='A motion prompt, e.g. "sit down, then wave your left paw"')],
    out: Annotated[Path, typer.Option("-o", "--out", help="Output folder")] = Path("out"),
    seed: Annotated[int, typer.Option(help="Variation seed")] = 0,
    robot_name: Annotated[str, typer.Option("--robot", help="Built-in robot or description YAML")] = "go2",
) -> None:
    """Render a prompt with the embedded `sim` generator: video.mp4, video.json, truth.npz, reference.png."""
    robot = load_robot(robot_name)
    try:
        proposal = parse_prompt(prompt)  # the sim generator plays vocabulary programs
    except ProposalError as exc:
        err.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(1) from exc
    generator = SimGenerator(robot)
    with progress_bar() as progress:
        task = progress.add_task("rendering", total=None, note="")
        try:
            result = generator.generate(
                proposal,
                canonical_reference(robot),
                robot.canonical_camera,
                seed,
                out,
                progress=lambda done, total: progress.update(task, completed=done, total=total),
            )
        except ChoreographyError as exc:
            err.print(f"[red]error:[/red] {exc}")
            raise typer.Exit(1) from exc
    console.print(
        f"{result.video}: {result.meta.num_frames} frames at {result.meta.fps:g} fps "
        f"({result.meta.width}×{result.meta.height}) — {proposal.instruction}"
    )


def generate_finetune_set(
    motions: Annotated[int, typer.Option(help="Choreographed motions")] = 190,
    views: Annotated[int, typer.Option(help="Camera views per motion")] = 10,
    out: Annotated[Path, typer.Option("-o", "--out", help="Output folder")] = Path("finetune_set"),
    seed: Annotated[int, typer.Option(help="Prompt and view seed")] = 0,
    max_seconds: Annotated[
        float, typer.Option(help="Longest motion: the fine-tuning window (longer clips would be left out)")
    ] = FinetuneConfig.num_frames / FinetuneConfig.fps,
) -> None:
    """Write the video–prompt fine-tuning set (mp4 files + metadata.csv with video,prompt)."""
    robot = load_robot("go2")
    proposals = GrammarProposer().propose(4 * motions, seed)  # room for the ones longer than the window
    with progress_bar() as progress:
        task = progress.add_task("rendering views", total=motions * views, note="")
        csv_path = export_finetune_set(
            robot, proposals, views, out, seed, progress=lambda done, total: progress.update(task, completed=done),
            max_seconds=max_seconds, motions=motions,
        )  # fmt: skip
    console.print(f"wrote {motions * views} videos and {csv_path}")
