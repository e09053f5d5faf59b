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
from pipeline.prompts.grammar import GrammarProposer
from pipeline.prompts.openai_compat import OpenAICompatProposer
from pipeline.prompts.proposal import ProposalError, parse_prompt
from pipeline.robot.model import load_robot
from services.settings import Settings

prompts_app = typer.Typer(help="Motion prompts.", no_args_is_help=True)
console = Console()


@prompts_app.command("propose")
def propose(
    n: Annotated[int, typer.Option("-n", help="How many prompts")] = 20,
    seed: Annotated[int, typer.Option(help="Same seed, same prompts")] = 0,
    backend: Annotated[str, typer.Option(help="grammar (built in) or openai (UNIMO_LLM_* settings)")] = "grammar",
    as_json: Annotated[bool, typer.Option("--json", help="JSON lines (the format `unimo submit -f` reads)")] = False,
) -> None:
    """Propose motion prompts: structured generation prompt, description and spoken instruction."""
    settings = Settings()
    try:
        if backend == "openai":
            proposer = OpenAICompatProposer(
                settings.llm_base_url, settings.llm_model, settings.llm_api_key, timeout_s=settings.llm_timeout_s
            )
            proposals = proposer.propose(n, seed)
        else:
            proposals = GrammarProposer().propose(n, seed)
    except ProposalError as exc:
        err.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(1) from exc
    if as_json:
        for p in proposals:
            console.print_json(
                json.dumps({"text": p.text, "instruction": p.instruction, "description": p.description}), indent=None
            )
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
        proposal = parse_prompt(prompt)
    except (ProposalError, ChoreographyError) as exc:
        err.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(1) from exc
    generator = SimGenerator(robot)
    with progress_bar() as progress:
        task = progress.add_task("rendering", total=None, note="")
        result = generator.generate(
            proposal,
            canonical_reference(robot),
            robot.canonical_camera,
            seed,
            out,
            progress=lambda done, total: progress.update(task, completed=done, total=total),
        )
    console.print(
        f"{result.video}: {result.meta.num_frames} frames at {result.meta.fps:g} fps "
        f"({result.meta.width}×{result.meta.height}) — {proposal.instruction}"
    )


def generate_finetune_set(
    motions: Annotated[int, typer.Option(help="Choreographed motions")] = 190,
    views: Annotated[int, typer.Option(help="Camera views per motion")] = 10,
    out: Annotated[Path, typer.Option("-o", "--out", help="Output folder")] = Path("finetune_set"),
    seed: Annotated[int, typer.Option(help="Prompt and view seed")] = 0,
) -> None:
    """Write the video–prompt fine-tuning set (mp4 files + metadata.csv with video,prompt)."""
    robot = load_robot("go2")
    proposals = GrammarProposer().propose(motions, seed)
    with progress_bar() as progress:
        task = progress.add_task("rendering views", total=motions * views, note="")
        csv_path = export_finetune_set(
            robot, proposals, views, out, seed, progress=lambda done, total: progress.update(task, completed=done)
        )
    console.print(f"wrote {motions * views} videos and {csv_path}")
