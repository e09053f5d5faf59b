"""``unimo alignment make-data | train | recognise``: the behaviour recogniser behind the alignment gate."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from api.cli.common import err, progress_bar
from pipeline.alignment.corpus import CorpusSettings
from pipeline.alignment.corpus_file import read_corpus, write_corpus, write_extracted_corpus
from pipeline.alignment.decode import decode
from pipeline.alignment.extracted_corpus import ExtractedCorpusSettings, Take
from pipeline.alignment.gate import alignment_gate
from pipeline.alignment.recogniser import Recogniser, RecogniserError
from pipeline.alignment.train import Corpus, TrainSettings, train
from pipeline.alignment.weights import DEFAULT_RECOGNISER
from pipeline.motion.formats import read_motions
from pipeline.motion.motion import MotionError
from pipeline.prompts.proposal import Proposal, ProposalError
from services.batch_settings import BatchSettings
from services.presets import with_preset
from services.settings import Settings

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


@app.command("make-extracted")
def make_extracted(
    out: Annotated[Path, typer.Option("-o", "--out", help="Corpus folder (an unfinished one is completed)")] = Path(
        "runs/alignment_extracted"
    ),
    clips: Annotated[int, typer.Option(min=2, help="Clips filmed and extracted")] = ExtractedCorpusSettings.clips,
    seed: Annotated[int, typer.Option(min=0)] = ExtractedCorpusSettings.seed,
    workers: Annotated[int, typer.Option(min=1, help="Processes, one clip each at a time")] = 2,
) -> None:
    """Choreograph random programs, film them with the sim generator and extract them as a batch would
    (alternately with the default settings and the quick preset's), keeping each frame's labels."""
    deployment = Settings().deployment()
    takes = []
    for preset in (None, "quick"):
        s = BatchSettings.model_validate(with_preset(preset, {})).resolved(deployment).stages
        takes.append(Take(s.generating.resolution_scale, s.extracting.fit))
    keypoints = deployment.keypoint_model(BatchSettings().resolved(deployment).stages.extracting.model)
    settings = ExtractedCorpusSettings(clips=clips, seed=seed)
    try:
        with progress_bar() as progress:
            task = progress.add_task("filming and extracting", total=clips, note="")
            path = write_extracted_corpus(
                out, settings, tuple(takes), keypoints, workers=workers,
                progress=lambda done, total: progress.update(task, completed=done),
            )  # fmt: skip
    except ValueError as exc:
        _fail(exc)
    kept, _, made = read_corpus(path)
    console.print(f"wrote {path}: {len(kept)} of {made['clips']} clips")


@app.command("train")
def train_command(
    data: Annotated[
        list[Path] | None,
        typer.Option(help="Corpus folder from `make-data` or `make-extracted`; repeat to train on several"),
    ] = None,
    out: Annotated[Path, typer.Option("-o", "--out", help="Checkpoint folder (resumes from latest.pt)")] = Path(
        "runs/alignment_model"
    ),
    steps: Annotated[int, typer.Option(min=1)] = TrainSettings.steps,
    batch: Annotated[int, typer.Option(min=1)] = TrainSettings.batch,
    seed: Annotated[int, typer.Option(min=0)] = TrainSettings.seed,
    init: Annotated[Path | None, typer.Option(help="Start from this recogniser's weights (fine-tuning)")] = None,
) -> None:
    """Train the recogniser; each corpus's held-out share is scored at every checkpoint."""
    corpora, recipe, robots = [], [], set()
    for folder in data or [Path("runs/alignment_corpus")]:
        try:
            clips, programs, made = read_corpus(folder)
        except (OSError, KeyError, ValueError) as exc:
            _fail(ValueError(f"{folder} is not a recogniser corpus: {exc}"))
        corpora.append(Corpus(made.get("kind", "choreographed") + ":" + folder.name, clips, programs))
        robots.add(made["robot"])
        if made.get("kind") == "extracted":
            made_clips = f"--clips {made['finished']} --seed {made['seed']}"
            recipe.append(f"unimo alignment make-extracted -o {folder} {made_clips}")
        else:
            recipe.append(
                f"unimo alignment make-data -o {folder} --clips {made['clips']} --seed {made['seed']} "
                f"--workers {made['workers']}"
            )
    if len(robots) > 1:
        _fail(ValueError(f"the corpora were made for different robots: {sorted(robots)}"))
    line = f"unimo alignment train {' '.join(f'--data {f}' for f in data or [])} --steps {steps} --batch {batch}"
    line += f" --seed {seed}"
    if init is not None:
        try:
            base = Recogniser.recipe_of(init)
        except (FileNotFoundError, RecogniserError) as exc:
            _fail(exc)
        recipe.insert(0, f"({base}) → {init.name}")
        line += f" --init {init.name}"
    with progress_bar() as progress:
        task = progress.add_task("training", total=steps, note="")

        def report(step: int, total: int, loss: float, evaluation) -> None:
            note = f"loss {loss:.3f}"
            if evaluation is not None:
                note += ", held-out programs " + ", ".join(
                    f"{k} {e.program_accuracy:.0%}" for k, e in evaluation.items()
                )
            progress.update(task, completed=step, note=note)

        try:
            path, evaluation = train(
                corpora, out, TrainSettings(steps=steps, batch=batch, seed=seed), robots.pop(),
                "; ".join([*recipe, line]), report, init,
            )  # fmt: skip
        except ValueError as exc:
            _fail(exc)
    for name, e in evaluation.items():
        console.print(f"{name}: held-out frames {e.frame_accuracy:.1%}, programs {e.program_accuracy:.1%} of {e.clips}")
    console.print(f"wrote {path}")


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
