"""The ``unimo`` command line.

A command's module is imported when that command runs: the control commands (``submit``, ``status``, ``apikey``)
start in about a second instead of paying the pipeline's imports (torch, MuJoCo, Warp) that the others need.
"""

from __future__ import annotations

import importlib
from typing import Annotated

import click
import typer
from typer.core import TyperGroup

from services.logs import configure_logging

# name: (module, attribute), a sub-app (a group of commands) or one command's function.
COMMANDS: dict[str, tuple[str, str]] = {
    "motion": ("api.cli.motion", "app"),
    "robot": ("api.cli.robot", "app"),
    "apikey": ("api.cli.control", "apikey_app"),
    "prompts": ("api.cli.generate", "prompts_app"),
    "keypoints": ("api.cli.extraction", "keypoints_app"),
    "alignment": ("api.cli.alignment", "app"),
    "gates": ("api.cli.gates", "app"),
    "finetune": ("api.cli.videomodel", "finetune_app"),
    "eval": ("api.cli.videomodel", "eval_app"),
    "extract": ("api.cli.extraction", "extract"),
    "generate": ("api.cli.generate", "generate"),
    "generate-finetune-set": ("api.cli.generate", "generate_finetune_set"),
    "submit": ("api.cli.control", "submit"),
    "status": ("api.cli.control", "status"),
    "cancel": ("api.cli.control", "cancel"),
    "serve": ("api.cli.serve", "serve"),
    "track": ("api.cli.track", "track"),
    "tracker": ("api.cli.tracker", "app"),
    "run": ("api.cli.run", "run"),
}


class LazyCommands(TyperGroup):
    """The commands of COMMANDS, each built from its module when asked for (by name, or for the help list)."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(COMMANDS)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name not in COMMANDS:
            return None
        module, attribute = COMMANDS[cmd_name]
        target = getattr(importlib.import_module(module), attribute)
        if isinstance(target, typer.Typer):
            command = typer.main.get_group(target)
        else:
            single = typer.Typer()
            single.command(cmd_name)(target)
            command = typer.main.get_command(single)
        command.name = cmd_name
        return command


app = typer.Typer(
    name="unimo",
    cls=LazyCommands,
    help="unimo: text prompts → expressive, physically tracked quadruped motions.",
    no_args_is_help=True,
    pretty_exceptions_show_locals=False,
)


@app.callback()
def _main(
    log_level: Annotated[str, typer.Option(help="DEBUG, INFO, WARNING or ERROR")] = "INFO",
    log_json: Annotated[bool, typer.Option(help="Logs as JSON lines")] = False,
) -> None:
    configure_logging(log_level, log_json)


if __name__ == "__main__":  # pragma: no cover
    app()
