"""Control-plane commands: ``unimo submit``, ``unimo status``, ``unimo apikey …``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import httpx
import typer
from rich.console import Console
from rich.table import Table

from api.cli.common import KeyOption, ServerOption, api_client, check, err, load_services
from services import apikeys

console = Console()
apikey_app = typer.Typer(help="Create, list and revoke API keys.", no_args_is_help=True)


def read_prompt_file(path: Path) -> list[object]:
    """One prompt per line (.txt) or one JSON object/string per line (.jsonl); blank lines skipped."""
    try:
        lines = [line.strip() for line in path.read_text(encoding="utf-8").splitlines()]
    except UnicodeDecodeError as exc:
        err.print(f"[red]error:[/red] {path} is not UTF-8 text ({exc})")
        raise typer.Exit(2) from exc
    lines = [line for line in lines if line and not line.startswith("#")]
    if path.suffix == ".jsonl":
        out = []
        for n, line in enumerate(lines, 1):
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError as exc:
                err.print(f"[red]error:[/red] {path}:{n}: not JSON: {exc.msg}")
                raise typer.Exit(2) from exc
        return out
    return lines


def upload_local_videos(client: httpx.Client, items: list[object]) -> None:
    """Upload, in place, each prompt's ``video`` that names a local file: the batch then names it by its key."""
    for item in items:
        if isinstance(item, dict) and isinstance(item.get("video"), str) and Path(item["video"]).is_file():
            with open(item["video"], "rb") as fh:
                uploaded = check(client.post("/api/v1/uploads", content=fh, headers={"Content-Type": "video/mp4"}))
            item["video"] = uploaded["key"]


def submit(
    prompts: Annotated[list[str] | None, typer.Argument(help="Prompts (or use --file / --propose)")] = None,
    file: Annotated[Path | None, typer.Option("--file", "-f", help="Prompt file: .txt lines or .jsonl")] = None,
    propose: Annotated[int | None, typer.Option(help="Let the prompt proposer write N prompts")] = None,
    candidates: Annotated[int, typer.Option(help="Candidate motions per prompt")] = 1,
    name: Annotated[str, typer.Option(help="Batch name")] = "",
    settings: Annotated[Path | None, typer.Option(help="JSON file of batch settings (gates, stages)")] = None,
    preset: Annotated[str | None, typer.Option(help="Named settings under the batch's own: quick or cpu")] = None,
    idempotency_key: Annotated[str | None, typer.Option(help="Resubmitting with the same key is a no-op")] = None,
    video: Annotated[
        list[Path] | None,
        typer.Option(
            help="A clip for each prompt argument, in order (repeat the option): uploaded, and its motion "
            'starts after generation. In a .jsonl file, a prompt\'s "video" may name a local mp4 too'
        ),
    ] = None,
    camera: Annotated[
        Path | None, typer.Option(help="Camera JSON of every --video (default: the robot's canonical camera)")
    ] = None,
    server: str | None = ServerOption,
    key: str | None = KeyOption,
) -> None:
    """Submit a batch of prompts, or of videos with their prompts."""
    videos = list(video or [])
    if videos and len(videos) != len(prompts or []):
        err.print(f"[red]error:[/red] {len(videos)} --video for {len(prompts or [])} prompt arguments: give one each")
        raise typer.Exit(2)
    filming = None
    if camera is not None:
        try:
            filming = json.loads(camera.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            err.print(f"[red]error:[/red] {camera}: not a camera JSON: {exc}")
            raise typer.Exit(2) from exc
    items: list[object] = list(prompts or [])
    if videos:
        with_camera = {"camera": filming} if filming else {}
        items = [{"text": t, "video": str(v), **with_camera} for t, v in zip(prompts or [], videos, strict=True)]
    if file is not None:
        items += read_prompt_file(file)
    body: dict[str, object] = {"name": name, "candidates_per_prompt": candidates}
    if items:
        body["prompts"] = items
    if propose is not None:
        body["propose"] = propose
    if settings is not None:
        body["settings"] = json.loads(settings.read_text())
    if preset is not None:
        body["preset"] = preset
    headers = {"Idempotency-Key": idempotency_key} if idempotency_key else {}
    with api_client(server, key) as client:
        upload_local_videos(client, items)
        batch = check(client.post("/api/v1/batches", json=body, headers=headers))
    console.print(f"batch [bold]{batch['id']}[/bold]: {batch['prompts']} prompts, {batch['motions']} motions")


def status(
    batch_id: Annotated[int | None, typer.Argument(help="A batch (default: all)")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the stats as JSON")] = False,
    server: str | None = ServerOption,
    key: str | None = KeyOption,
) -> None:
    """Where every motion is: the gate funnel and per-state counts."""
    with api_client(server, key) as client:
        show_status(client, batch_id, as_json)


def show_status(client: httpx.Client, batch_id: int | None, as_json: bool) -> None:
    stats = check(client.get("/api/v1/stats", params={"batch_id": batch_id} if batch_id else {}))
    batches = check(client.get("/api/v1/batches", params={"limit": 20}))
    if as_json:
        console.print_json(json.dumps(stats))
        return
    scope = f"batch {batch_id}" if batch_id else "all batches"
    funnel = Table(
        "stage",
        "entered",
        "passed",
        "rejected",
        "failed",
        "in progress",
        "pass rate",
        title=f"Gate funnel — {scope} ({stats['total']} motions)",
    )
    for g in stats["funnel"]:
        rate = "—" if g["pass_rate"] is None else f"{100 * g['pass_rate']:.1f} %"
        funnel.add_row(
            g["stage"], *(str(g[k]) for k in ("entered", "passed", "rejected", "failed", "in_progress")), rate
        )
    console.print(funnel if stats["funnel"] else "no stage has run yet")
    if stats.get("imported"):
        console.print(f"{stats['imported']} motions brought their video (no generation row): they entered after it")
    if stats.get("tracking_paths"):
        paths = ", ".join(
            f"{p} {n['accepted']} accepted / {n['rejected']} rejected" for p, n in stats["tracking_paths"].items()
        )
        console.print(f"tracking started: {paths}")
    reasons = [(stage, why, n) for stage, kinds in stats["rejection_reasons"].items() for why, n in kinds.items()]
    if reasons:
        why = Table("stage", "why", "motions", title="Why the others did not pass")
        for stage, text, n in sorted(reasons, key=lambda r: -r[2]):
            why.add_row(stage, text, str(n))
        console.print(why)
    states = ", ".join(f"{k} {v}" for k, v in stats["states"].items() if v)
    console.print(f"states: {states or 'no motions'}")
    if not batch_id and batches["items"]:
        table = Table("batch", "name", "finished", "accepted", "rejected", "failed", "cancelled", title="Batches")
        for b in batches["items"]:
            c = b["counts"]
            table.add_row(
                str(b["id"]),
                b["name"] or "—",
                f"{b['finished']}/{b['motions']}",
                str(c["accepted"]),
                str(c["rejected"]),
                str(c["failed"]),
                str(c["cancelled"]),
            )
        console.print(table)


def cancel(
    batch_id: Annotated[int, typer.Argument()], server: str | None = ServerOption, key: str | None = KeyOption
) -> None:
    """Cancel a batch: its motions that have not ended stop."""
    with api_client(server, key) as client:
        batch = check(client.post(f"/api/v1/batches/{batch_id}/cancel"))
    console.print(f"batch {batch_id}: {batch['counts']['cancelled']} motions cancelled")


@apikey_app.command("create")
def apikey_create(name: Annotated[str, typer.Argument(help="Who or what the key is for")]) -> None:
    """Create a key; the token is printed once and only its hash is stored."""
    services = load_services()
    with services.db.session() as s:
        key, token = apikeys.create_key(s, name)
    err.print(f"key {key.id} ({key.prefix}…) for {name!r}; store the token now, it is not shown again:")
    console.print(token)


@apikey_app.command("list")
def apikey_list() -> None:
    services = load_services()
    table = Table("id", "name", "prefix", "created", "revoked")
    with services.db.session() as s:
        for k in apikeys.list_keys(s):
            table.add_row(
                str(k.id),
                k.name,
                k.prefix,
                k.created_at.isoformat(timespec="seconds"),
                k.revoked_at.isoformat(timespec="seconds") if k.revoked_at else "",
            )
    console.print(table)


@apikey_app.command("revoke")
def apikey_revoke(key_id: Annotated[int, typer.Argument()]) -> None:
    services = load_services()
    with services.db.session() as s:
        if not apikeys.revoke(s, key_id):
            err.print(f"[red]no active key {key_id}[/red]")
            raise typer.Exit(1)
    console.print(f"revoked key {key_id}")
