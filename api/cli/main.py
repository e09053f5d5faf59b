"""The ``unimo`` command line.

A command's module is imported when that command runs: the control commands (``submit``, ``status``, ``apikey``)
start in about a second instead of paying the pipeline's imports (torch, MuJoCo, Warp) that the others need,
and ``unimo --help`` reads each command's help from its module's source without importing any.
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
from pathlib import Path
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

    listing = False  # while the group's help is written: its commands only say what they do

    def format_help(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        self.listing = True
        try:
            super().format_help(ctx, formatter)
        finally:
            self.listing = False

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name not in COMMANDS:
            return None
        module, attribute = COMMANDS[cmd_name]
        if self.listing:
            return click.Command(cmd_name, help=help_text(module, attribute))
        target = getattr(importlib.import_module(module), attribute)
        if isinstance(target, typer.Typer):
            command = typer.main.get_group(target)
        else:
            single = typer.Typer()
            single.command(cmd_name)(target)
            command = typer.main.get_command(single)
        command.name = cmd_name
        return command


def help_text(module: str, attribute: str) -> str:
    """The help that ``attribute`` of ``module`` gives its command, read from the module's source: a sub-app's
    ``typer.Typer(help=...)``, or a command function's docstring."""
    spec = importlib.util.find_spec(module)
    if spec is None or spec.origin is None:
        raise LookupError(f"no module {module}")
    for node in ast.parse(Path(spec.origin).read_text()).body:
        if isinstance(node, ast.FunctionDef) and node.name == attribute:
            return ast.get_docstring(node) or ""
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == attribute for t in node.targets):
            if isinstance(node.value, ast.Call):
                for keyword in node.value.keywords:
                    if keyword.arg == "help" and isinstance(keyword.value, ast.Constant):
                        return str(keyword.value.value)
            return ""
    raise LookupError(f"{module} defines no {attribute}")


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
