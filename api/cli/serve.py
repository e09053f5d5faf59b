"""``unimo serve``: the API and dashboard, with the dispatcher working in the same process."""

from __future__ import annotations

import importlib
import threading
from typing import Annotated

import typer
import uvicorn

from api.app import create_app
from api.cli.common import err, load_services
from services.acceptance import DatasetAcceptor
from services.dispatcher import Dispatcher
from workers import runtime
from workers.contract import StageSpec
from workers.pipeline import default_pipeline


def load_pipeline(ref: str) -> list[StageSpec]:
    """`module:attr` naming a list of StageSpec or a function returning one."""
    module_name, _, attr = ref.partition(":")
    if not attr:
        raise typer.BadParameter("expected MODULE:ATTR, e.g. mypkg.stages:pipeline")
    try:
        target = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as exc:
        raise typer.BadParameter(f"cannot load {ref}: {exc}") from exc
    specs = target() if callable(target) else target
    if not specs or not all(isinstance(s, StageSpec) for s in specs):
        raise typer.BadParameter(f"{ref} did not give a list of StageSpec")
    return list(specs)


def serve(
    host: Annotated[str, typer.Option(help="Interface to listen on")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="Port")] = 8000,
    pipeline: Annotated[
        str | None, typer.Option(help="Stages to dispatch, MODULE:ATTR (default: the product's pipeline)")
    ] = None,
    dispatch: Annotated[bool, typer.Option(help="Dispatch submitted work (off: API and dashboard only)")] = True,
) -> None:
    """Run the REST API and dashboard, and dispatch submitted work over Ray."""
    services = load_services()
    stop = threading.Event()
    worker: threading.Thread | None = None
    if dispatch:
        specs = load_pipeline(pipeline) if pipeline else default_pipeline(services.settings.stage_resources)
        runtime.connect(services.settings.ray_address, services.settings.ray_num_cpus)
        acceptor = DatasetAcceptor(services.artifacts, services.dataset)
        dispatcher = Dispatcher(services.db, specs, services.artifacts, services.settings, acceptor=acceptor)
        worker = threading.Thread(target=dispatcher.serve, args=(stop,), name="dispatcher", daemon=True)
        worker.start()
        err.print(f"dispatching stages {[s.stage for s in specs]} as {dispatcher.name}")
    else:
        err.print("--no-dispatch: serving the API and dashboard only")
    err.print(f"dashboard: http://{host}:{port}/   API: http://{host}:{port}/docs")
    try:
        uvicorn.run(create_app(services), host=host, port=port, log_level="info")
    finally:
        stop.set()
        if worker is not None:
            worker.join(timeout=30)
