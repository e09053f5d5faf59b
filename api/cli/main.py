"""The ``unimo`` command line."""

from __future__ import annotations

import typer

from api.cli import motion, robot

app = typer.Typer(
    name="unimo",
    help="unimo: text prompts → expressive, physically tracked quadruped motions.",
    no_args_is_help=True,
    pretty_exceptions_show_locals=False,
)
app.add_typer(motion.app, name="motion")
app.add_typer(robot.app, name="robot")


if __name__ == "__main__":  # pragma: no cover
    app()
