"""``unimo motion``: inspect and convert motion files."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import track
from rich.table import Table

from pipeline.motion import MotionError
from pipeline.motion.features import NUMERIC_FEATURES, MotionFeatures, motion_features, summarize
from pipeline.motion.formats import MotionFormat, find_motion_files, read_motions, write_motion
from pipeline.motion.resample import resample
from pipeline.robot.description import DescriptionError
from pipeline.robot.model import load_robot

app = typer.Typer(help="Inspect and convert motion files.", no_args_is_help=True)
console = Console()
err = Console(stderr=True)

_COLUMNS = {  # feature → (header, format); units in the caption
    "duration": ("dur", "{:.2f}"),
    "yaw_total": ("yaw", "{:.1f}"),
    "pitch_range": ("pitch", "{:.1f}"),
    "root_z_range": ("root-Z", "{:.3f}"),
    "static_ratio": ("static", "{:.2f}"),
    "fr_diff": ("F-R", "{:.1f}"),
    "joint_std": ("jstd", "{:.1f}"),
}
_CAPTION = (
    "dur s · yaw total ° · pitch range ° · root-Z range m · static ratio · "
    "F-R front-rear asymmetry ° · jstd mean joint std °"
)


def _table(features: list[MotionFeatures]) -> Table:
    table = Table(title="Kinematic diversity features", caption=_CAPTION, show_footer=len(features) > 1)
    summary = summarize(features)
    table.add_column("motion", footer=f"mean ({summary.count})", no_wrap=True)
    table.add_column("frames", justify="right", footer=str(sum(f.frames for f in features)))
    table.add_column("fps", justify="right")
    for key in NUMERIC_FEATURES:
        header, fmt = _COLUMNS[key]
        table.add_column(header, justify="right", footer=fmt.format(summary.mean[key]))
    for f in features:
        table.add_row(
            f.name, str(f.frames), f"{f.fps:.1f}", *(_COLUMNS[k][1].format(getattr(f, k)) for k in NUMERIC_FEATURES)
        )
    return table


@app.command()
def stats(
    paths: Annotated[list[Path], typer.Argument(help="Motion files or folders (npz, pkl, AMP json/txt).")],
    json_out: Annotated[Path | None, typer.Option("--json", help="Also write features and summary as JSON.")] = None,
) -> None:
    """Print kinematic diversity features of motions and their dataset summary."""
    files = find_motion_files(paths)
    if not files:
        err.print("[red]no motion files found[/red]")
        raise typer.Exit(2)
    features: list[MotionFeatures] = []
    failures: dict[str, str] = {}
    for path in track(files, description="reading motions", console=err, transient=True):
        try:
            features.extend(motion_features(m) for m in read_motions(path))
        except MotionError as exc:  # one bad file never hides the others
            failures[str(path)] = str(exc)
    if features:
        console.print(_table(features))
    for path, reason in failures.items():
        err.print(f"[yellow]skipped[/yellow] {path}: {reason}")
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(
            json.dumps(
                {
                    "motions": [f.as_dict() for f in features],
                    "summary": summarize(features).as_dict(),
                    "skipped": failures,
                },
                indent=2,
            )
        )
        err.print(f"wrote {json_out}")
    if not features:
        raise typer.Exit(1)


@app.command()
def convert(
    source: Annotated[Path, typer.Argument(help="Motion file to read.")],
    target: Annotated[Path, typer.Argument(help="File to write.")],
    to: Annotated[MotionFormat, typer.Option(help="Output format.")] = MotionFormat.NATIVE,
    fps: Annotated[float | None, typer.Option(help="Resample to this frame rate first (e.g. 50).")] = None,
    robot_name: Annotated[str, typer.Option("--robot", help="Built-in robot name or description YAML.")] = "go2",
) -> None:
    """Convert a motion between formats (optionally resampling)."""
    try:
        robot = load_robot(robot_name)
        motions = read_motions(source, robot.description.anchor_body)
        if len(motions) != 1:
            raise MotionError(f"{source} holds {len(motions)} motions; convert expects one")
        motion = resample(motions[0], fps) if fps else motions[0]
        motion.check_joint_limits(robot.joint_limits)
        path = write_motion(motion, target, to, robot)
    except (MotionError, DescriptionError) as exc:
        err.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(1) from exc
    console.print(f"wrote {path} ({motion.num_frames} frames at {motion.fps:g} fps, {to})")
