"""``unimo keypoints make-data | train`` and ``unimo extract``."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from api.cli.common import err, progress_bar
from pipeline.extraction.extract import extract as run_extraction
from pipeline.extraction.fit_file import FitRecord, save_fit
from pipeline.extraction.keypoints import (
    KeypointDataset,
    KeypointDetector,
    ModelConfig,
    TrainSettings,
    train,
)
from pipeline.extraction.synthetic import SynthSettings, make_dataset
from pipeline.extraction.weights import DEFAULT_CHECKPOINT
from pipeline.generation.video_io import VideoError, VideoMeta
from pipeline.motion.formats.native import write_native
from pipeline.robot.camera import Camera
from pipeline.robot.model import Robot, load_robot

keypoints_app = typer.Typer(help="The keypoint model: training data and training.", no_args_is_help=True)
console = Console()


@keypoints_app.command("make-data")
def make_data(
    out: Annotated[Path, typer.Option("-o", "--out", help="Dataset folder")] = Path("runs/keypoint_data"),
    count: Annotated[int, typer.Option(help="Rendered samples")] = SynthSettings.count,
    seed: Annotated[int, typer.Option()] = SynthSettings.seed,
    crop: Annotated[int, typer.Option(help="Crop side in pixels (the model's input)")] = SynthSettings.crop,
    workers: Annotated[int, typer.Option(min=1, help="Rendering processes (the data do not depend on it)")] = 1,
) -> None:
    """Render randomised poses, views, lights and colours with their 2D landmarks and visibility."""
    robot = load_robot("go2")
    with progress_bar() as progress:
        task = progress.add_task("rendering", total=count, note="")
        make_dataset(
            robot,
            out,
            SynthSettings(count=count, seed=seed, crop=crop),
            progress=lambda done, total: progress.update(task, completed=done),
            workers=workers,
        )
    console.print(f"wrote {count} samples to {out}")


@keypoints_app.command("train")
def train_command(
    data: Annotated[Path, typer.Option(help="Dataset folder from `unimo keypoints make-data`")] = Path(
        "runs/keypoint_data"
    ),
    out: Annotated[Path, typer.Option("-o", "--out", help="Checkpoint folder")] = Path("runs/keypoint_model"),
    steps: Annotated[int, typer.Option()] = TrainSettings.steps,
    batch: Annotated[int, typer.Option()] = TrainSettings.batch,
    device: Annotated[str, typer.Option(help="cpu or cuda")] = TrainSettings.device,
    resume: Annotated[bool, typer.Option(help="Continue from latest.pt if present")] = True,
    small: Annotated[bool, typer.Option(help="Half-width backbone (the CPU recipe: use with 128-px crops)")] = False,
) -> None:
    """Train the heatmap keypoint model; checkpoints record the landmark set, crop size and architecture."""
    dataset = KeypointDataset(data)
    config = ModelConfig(landmarks=len(dataset.info["landmarks"]), crop=dataset.info["crop"])
    if small:
        config = replace(config, widths=tuple(w // 2 for w in config.widths), head=config.head // 2)
    with progress_bar() as progress:
        task = progress.add_task("training", total=steps, note="")
        final = train(
            dataset,
            out,
            TrainSettings(steps=steps, batch=batch, device=device),
            config,
            resume,
            progress=lambda step, total, loss: progress.update(task, completed=step, note=f"loss {loss:.3f}"),
        )
    console.print(f"wrote {final}")


def _video_meta(video: Path, camera: Path | None, robot: Robot) -> VideoMeta:
    """A clip's own metadata (ours carry it beside them), else the video as it is, filmed by the named camera or
    the canonical one."""
    beside = video.with_suffix(".json")
    if camera is None:
        return (
            VideoMeta.read(beside)
            if beside.exists()
            else VideoMeta.of_video(video, robot.canonical_camera, robot.description.name)
        )
    try:
        data = json.loads(camera.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise VideoError(f"{camera}: unreadable camera JSON: {exc}") from exc
    if isinstance(data, dict) and "camera" in data:
        return VideoMeta.read(camera)
    try:
        filming = Camera.from_dict(data)
    except (KeyError, TypeError, ValueError) as exc:
        raise VideoError(f"{camera}: not a camera (width, height, fovy, position, rotation): {exc}") from exc
    return VideoMeta.of_video(video, filming, robot.description.name)


def extract(
    video: Annotated[Path, typer.Argument(help="An mp4: from our generators, a video model elsewhere or a camera")],
    out: Annotated[Path, typer.Option("-o", "--out", help="Motion file to write (.npz)")] = Path("motion.npz"),
    camera: Annotated[
        Path | None,
        typer.Option(
            help="The camera: a camera JSON (width, height, fovy, position, rotation) or a clip's metadata JSON. "
            "Default: VIDEO with .json where there is one, else the robot's canonical camera at the video's size"
        ),
    ] = None,
    model: Annotated[
        Path, typer.Option(help="Keypoint model checkpoint (default: the built-in one)")
    ] = DEFAULT_CHECKPOINT,
    fit: Annotated[
        Path | None, typer.Option(help="Where to write the fit (fit.npz layout; default: OUT with .fit.npz)")
    ] = None,
) -> None:
    """Recover the 3D trajectory of a video, write it and its fit, and print the reprojection error summary."""
    robot = load_robot("go2")
    try:
        meta = _video_meta(video, camera, robot)
        if not model.exists():
            raise VideoError(f"no keypoint model at {model}: train one with `unimo keypoints train`")
        result = run_extraction(robot, KeypointDetector(model), video, meta)
    except (VideoError, ValueError) as exc:
        err.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(1) from exc
    write_native(result.fit.motion.with_meta(source=str(video)), out, robot.description.joints)
    save_fit(FitRecord.of(result), fit or out.with_suffix(".fit.npz"))
    console.print(
        f"{out}: {result.fit.motion.num_frames} frames at 50 Hz; reprojection mean "
        f"{result.fit.mean_px:.2f} px, max {result.fit.max_px:.2f} px; feet planted "
        f"{100 * result.fit.contact.mean():.0f} % of the time"
    )
