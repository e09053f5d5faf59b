"""``unimo serve``: the API and dashboard, with the dispatcher working in the same process."""

from __future__ import annotations

import threading
from typing import Annotated

import typer
import uvicorn

from api.app import create_app
from api.cli.common import err
from services.engine import StageSpecsError, build_engine


def serve(
    host: Annotated[str, typer.Option(help="Interface to listen on")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="Port")] = 8000,
    pipeline: Annotated[
        str | None, typer.Option(help="Stage specs to dispatch, MODULE:ATTR (default: the product's stages)")
    ] = None,
    dispatch: Annotated[bool, typer.Option(help="Dispatch submitted work (off: API and dashboard only)")] = True,
) -> None:
    """Run the REST API and dashboard, and dispatch submitted work over Ray."""
    try:
        engine = build_engine(stage_specs=pipeline)
    except StageSpecsError as exc:
        raise typer.BadParameter(str(exc), param_hint="--pipeline") from None
    stop = threading.Event()
    worker: threading.Thread | None = None
    if dispatch:
        dispatcher = engine.dispatcher()
        engine.services.dispatcher_status = dispatcher.status
        worker = threading.Thread(target=dispatcher.serve, args=(stop,), name="dispatcher", daemon=True)
        worker.start()
        err.print(f"dispatching stages {engine.stages} as {dispatcher.name}")
    else:
        err.print("--no-dispatch: serving the API and dashboard only")
    err.print(f"dashboard: http://{host}:{port}/   API: http://{host}:{port}/docs")
    try:
        uvicorn.run(create_app(engine.services), host=host, port=port, log_level="info")
    finally:
        stop.set()
        if worker is not None:
            worker.join(timeout=30)
