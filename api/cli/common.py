"""What the control-plane commands share: settings, the services, and a client for the API.

Without ``--server`` the commands talk to the embedded control plane in this process (SQLite under
UNIMO_HOME) through the very same API code a server runs, so both paths behave alike.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx
import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from pipeline.private_files import write_private
from services import apikeys
from services.container import Services, build_services
from services.settings import Settings

err = Console(stderr=True)


def progress_bar() -> Progress:
    """The CLI's progress bar (on stderr, gone when done); a `note` field shows e.g. the loss."""
    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        TextColumn("{task.fields[note]}"),
        console=err,
        transient=True,
    )


def load_services() -> Services:
    return build_services(Settings())


def _local_key(services: Services) -> str:
    """The embedded control plane's own CLI key, kept beside its database (mode 600)."""
    path = Path(services.settings.home) / "cli.key"
    if path.exists():
        token = path.read_text().strip()
        with services.db.session() as s:
            if apikeys.verify(s, token):
                return token
    with services.db.session() as s:
        token = apikeys.create_key(s, "local cli")[1]
    write_private(path, token)
    return token


@contextmanager
def api_client(server: str | None, key: str | None, services: Services | None = None) -> Iterator[httpx.Client]:
    """A client of a running server, or of the embedded control plane (``services``, built here if not given)."""
    if server:
        headers = {"Authorization": f"Bearer {key}"} if key else {}
        with httpx.Client(base_url=server.rstrip("/"), headers=headers, timeout=60) as client:
            yield client
        return
    with warnings.catch_warnings():  # starlette's note about a future httpx; nothing for users to do
        warnings.simplefilter("ignore")
        from fastapi.testclient import TestClient  # an in-process transport to the same app

    from api.app import create_app

    services = services or load_services()
    token = key or _local_key(services)
    with TestClient(create_app(services), headers={"Authorization": f"Bearer {token}"}) as client:
        yield client


def check(response: httpx.Response) -> dict:
    if response.status_code >= 400:
        try:
            detail = response.json().get("detail")
        except ValueError:
            detail = response.text
        err.print(f"[red]error {response.status_code}:[/red] {detail}")
        raise typer.Exit(1)
    return response.json()


ServerOption = typer.Option(None, "--server", envvar="UNIMO_SERVER", help="URL of a running `unimo serve`")
KeyOption = typer.Option(None, "--key", envvar="UNIMO_API_KEY", help="API key for writes")
