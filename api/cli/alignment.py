"""``unimo alignment make-data | train | recognise``: the behaviour recogniser behind the alignment gate."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from api.cli.common import err, progress_bar
from pipeline.alignment.corpus import CorpusSettings
from pipeline.alignment.corpus_file import read_corpus, write_corpus
from pipeline.alignment.decode import decode
from pipeline.alignment.gate import alignment_gate
from pipeline.alignment.recogniser import DEFAULT_RECOGNISER, Recogniser, RecogniserError
from pipeline.alignment.train import TrainSettings, train
from pipeline.motion.formats import read_motions
from pipeline.motion.motion import MotionError
from pipeline.prompts.proposal import Proposal, ProposalError

app = typer.Typer(help="The behaviour recogniser: training data, training, and reading a motion.", no_args_is_help=True)
console = Console()


@app.command("make-data")
def make_data(
    out: Annotated[Path, typer.Option("-o", "--out", help="Corpus folder")] = Path("runs/alignment_corpus"),
    clips: Annotated[int, typer.Option(min=2, help="Choreographed clips")] = 1200,
    seed: Annotated[int, typer.Option(min=0)] = 0,
    workers: Annotated[int, typer.Option(min=1, help="Processes (choreography is the slow part)")] = 2,
) -> None:
    """Choreograph random behaviour programs with per-frame labels (behaviour, side, repetitions)."""
    with console.status(f"choreographing {clips} clips in {workers} processes"):
        path = write_corpus(out, CorpusSettings(clips=clips, seed=seed), workers=workers)
    console.print(f"wrote {path}")


@app.command("train")
def train_command(
    data: Annotated[Path, typer.Option(help="Corpus folder from `unimo alignment make-data`")] = Path(
        "runs/alignment_corpus"
    ),
    out: Annotated[Path, typer.Option("-o", "--out", help="Checkpoint folder (resumes from latest.pt)")] = Path(
        "runs/alignment_model"
    ),
    steps: Annotated[int, typer.Option(min=1)] = TrainSettings.steps,
    batch: Annotated[int, typer.Option(min=1)] = TrainSettings.batch,
    seed: Annotated[int, typer.Option(min=0)] = TrainSettings.seed,
) -> None:
    """Train the recogniser; the held-out share of the corpus is scored at every checkpoint."""
    clips, programs, made = read_corpus(data)
    recipe = (
        f"unimo alignment make-data --clips {made['clips']} --seed {made['seed']} --workers {made['workers']}; "
        f"unimo alignment train --steps {steps} --batch {batch} --seed {seed}"
    )
    with progress_bar() as progress:
        task = progress.add_task("training", total=steps, note="")

        def report(step: int, total: int, loss: float, evaluation) -> None:
            note = f"loss {loss:.3f}"
            if evaluation is not None:
                note += f", held-out programs {evaluation.program_accuracy:.0%}"
            progress.update(task, completed=step, note=note)

        path, evaluation = train(
            clips, programs, out, TrainSettings(steps=steps, batch=batch, seed=seed), made["robot"], recipe, report
        )
    console.print(
        f"wrote {path}: held-out frames {evaluation.frame_accuracy:.1%}, programs {evaluation.program_accuracy:.1%} "
        f"of {evaluation.clips}"
    )


@app.command("recognise")
def recognise(
    motion: Annotated[Path, typer.Argument(help="A motion file (any format `unimo motion` reads; its first motion)")],
    prompt: Annotated[str | None, typer.Option(help="Judge it against this prompt, as the alignment gate does")] = None,
    checkpoint: Annotated[Path, typer.Option(help="Recogniser checkpoint")] = DEFAULT_RECOGNISER,
) -> None:
    """Say which behaviours a motion shows, in order, with side and count."""
    try:
        recogniser = Recogniser.load(checkpoint)
        trajectory = read_motions(motion)[0]
    except (FileNotFoundError, RecogniserError, MotionError) as exc:
        _fail(exc)
    recognition = decode(recogniser.probabilities(trajectory))
    for c in recognition.calls:
        console.print(
            f"{c.start_s:6.2f}–{c.end_s:6.2f} s  {c.call.name:<14} {c.call.side or c.call.direction:<6} "
            f"×{c.call.repetitions}  p={c.confidence:.2f}"
        )
    console.print(recognition.summary())
    if prompt is not None:
        try:
            decision = alignment_gate(Proposal.written(prompt), recognition)
        except ProposalError as exc:
            _fail(exc)
        console.print(("aligned: " if decision.passed else "not aligned: ") + decision.reason)


def _fail(exc: Exception) -> None:
    err.print(f"[red]error:[/red] {exc}")
    raise typer.Exit(1) from exc
