"""The ``unimo`` command line."""

from __future__ import annotations

from typing import Annotated

import typer

from api.cli import alignment, control, extraction, gates, generate, motion, robot, run, serve, track, videomodel
from services.logs import configure_logging

app = typer.Typer(
    name="unimo",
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


app.add_typer(motion.app, name="motion")
app.add_typer(robot.app, name="robot")
app.add_typer(control.apikey_app, name="apikey")
app.add_typer(generate.prompts_app, name="prompts")
app.add_typer(extraction.keypoints_app, name="keypoints")
app.add_typer(alignment.app, name="alignment")
app.add_typer(gates.app, name="gates")
app.add_typer(videomodel.finetune_app, name="finetune")
app.add_typer(videomodel.eval_app, name="eval")
app.command()(extraction.extract)
app.command()(generate.generate)
app.command("generate-finetune-set")(generate.generate_finetune_set)
app.command()(control.submit)
app.command()(control.status)
app.command()(control.cancel)
app.command()(serve.serve)
app.command()(track.track)
app.command()(run.run)


if __name__ == "__main__":  # pragma: no cover
    app()
