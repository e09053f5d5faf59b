"""``unimo robot``: look at and export robot models."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from pipeline.robot.description import DescriptionError
from pipeline.robot.model import load_robot

app = typer.Typer(help="Robot models and descriptions.", no_args_is_help=True)
console = Console()


def _load(name: str, model: Path | None):
    try:
        return load_robot(name, model_path=model)
    except DescriptionError as exc:
        Console(stderr=True).print(f"[red]error:[/red] {exc}")
        raise typer.Exit(1) from exc


@app.command()
def info(
    name: Annotated[str, typer.Argument(help="Built-in robot name or description YAML.")] = "go2",
    model: Annotated[Path | None, typer.Option(help="MJCF/URDF to use instead of the description's model.")] = None,
) -> None:
    """Show joints, limits, default pose, mass and landmarks of a robot."""
    robot = _load(name, model)
    d = robot.description
    console.print(
        f"[bold]{d.name}[/bold]  model: {model or d.model}  anchor: {d.anchor_body}  "
        f"mass: {robot.model.body_subtreemass[robot.body_ids[0]]:.2f} kg  bodies: {len(robot.body_names)}"
    )
    joints = Table("joint", "lower", "upper", "default", "kp", "kd", title="joints (state order)")
    for k, jn in enumerate(d.joints):
        lo, hi = robot.joint_limits[k]
        joints.add_row(jn, f"{lo:.3f}", f"{hi:.3f}", f"{d.default_pose.joints[k]:.2f}", f"{d.kp[k]:g}", f"{d.kd[k]:g}")
    console.print(joints)
    console.print("landmarks: " + ", ".join(d.landmark_names))


@app.command("export")
def export(
    output: Annotated[Path, typer.Argument(help="Where to write the MJCF scene.")],
    name: Annotated[str, typer.Option(help="Built-in robot name or description YAML.")] = "go2",
) -> None:
    """Write the robot's scene (robot, floor, lights, canonical camera) as MJCF."""
    robot = _load(name, None)
    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_text(robot.spec.to_xml())
    console.print(f"wrote {output}")
