"""Control-plane figures (printed, never asserted):

1. submitting a 10,000-prompt batch (API → SQL record);
2. dispatcher overhead per stage transition, with no-op stages on local Ray;
3. API latency p50/p99 of motion listing and stats with 100,000 motions in SQLite.

    .venv/bin/python bench/control_plane.py [--motions 100000] [--transitions 600]
"""

from __future__ import annotations

import argparse
import platform
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

from fastapi.testclient import TestClient
from sqlalchemy import insert, select, update

from api.app import create_app
from services import apikeys, records
from services.container import Services
from services.dataset import DatasetStore
from services.db import Database
from services.dispatcher import Dispatcher
from services.logs import configure_logging
from services.models import Motion, StageRun, utcnow
from services.records import PromptIn
from services.settings import Settings
from workers import runtime
from workers.artifacts import ArtifactStore
from workers.contract import StageContext, StageResult, StageSpec


def noop(ctx: StageContext) -> StageResult:
    return StageResult()


def _services(home: Path) -> Services:
    db = Database(f"sqlite:///{home / 'unimo.db'}")
    return Services(
        Settings(home=home, max_prompts_per_batch=20_000, max_request_bytes=20_000_000),
        db,
        ArtifactStore(str(home / "artifacts")),
        DatasetStore(home / "dataset"),
    )


def bench_submit(home: Path, prompts: int) -> None:
    services = _services(home)
    with services.db.session() as s:
        token = apikeys.create_key(s, "bench")[1]
    client = TestClient(create_app(services))
    body = {"prompts": [f"sit down and wave your paw, variant {i}" for i in range(prompts)], "name": "bench"}
    t0 = time.perf_counter()
    r = client.post("/api/v1/batches", json=body, headers={"Authorization": f"Bearer {token}"})
    dt = time.perf_counter() - t0
    assert r.status_code == 201, r.text
    print(f"submit {prompts:,} prompts via the API: {dt:.2f} s ({prompts / dt:,.0f} prompts/s)")


def bench_dispatcher(home: Path, motions: int) -> None:
    services = _services(home)
    specs = [StageSpec(stage, noop, num_cpus=0.25) for stage in ("generating", "semantic_gate", "tracking")]
    with services.db.session() as s:
        batch, _ = records.create_batch(s, [PromptIn(f"p{i}", {}) for i in range(motions)], {})
    runtime.connect(num_cpus=2)
    settings = Settings(home=home, max_in_flight=32, poll_s=0.01, heartbeat_s=5, reconcile_s=10)
    dispatcher = Dispatcher(services.db, specs, services.artifacts, settings)
    t0 = time.perf_counter()
    assert dispatcher.run(batch.id, timeout_s=1800)
    dt = time.perf_counter() - t0
    dispatcher.stop()
    transitions = motions * len(specs)
    print(
        f"dispatcher: {transitions:,} no-op stage tries in {dt:.1f} s → {1000 * dt / transitions:.2f} ms per "
        f"transition (claim + Ray task + record), {transitions / dt:,.0f} transitions/s, max_in_flight 32"
    )


def _seed_bulk(db: Database, motions: int) -> None:
    """100k motions in realistic end states, with gate stage runs, written in bulk."""
    with db.session() as s:
        batch, _ = records.create_batch(s, [PromptIn(f"prompt {i}", {}) for i in range(motions)], {})
        ids = s.scalars(select(Motion.id).where(Motion.batch_id == batch.id)).all()
        batch_id = batch.id
    now = utcnow()
    runs, states = [], []
    for k, motion_id in enumerate(ids):
        end = k % 10  # 0-5 accepted, 6-7 semantic reject, 8-9 geometric reject
        runs.append(
            {
                "motion_id": motion_id,
                "batch_id": batch_id,
                "stage": "generating",
                "attempt": 1,
                "state": "succeeded",
                "not_before": now,
                "created_at": now,
                "metrics": {},
                "outputs": {"video": f"m{motion_id}/v.mp4"},
            }
        )
        sim = 0.80 + (k % 17) / 100
        runs.append(
            {
                "motion_id": motion_id,
                "batch_id": batch_id,
                "stage": "semantic_gate",
                "attempt": 1,
                "not_before": now,
                "created_at": now,
                "state": "rejected" if end in (6, 7) else "succeeded",
                "metrics": {"similarity": sim},
                "outputs": {},
            }
        )
        if end not in (6, 7):
            runs.append(
                {
                    "motion_id": motion_id,
                    "batch_id": batch_id,
                    "stage": "geometric_gate",
                    "attempt": 1,
                    "not_before": now,
                    "created_at": now,
                    "state": "rejected" if end >= 8 else "succeeded",
                    "metrics": {"reprojection_mean_px": 5 + k % 30, "reprojection_max_px": 30 + k % 120},
                    "outputs": {},
                }
            )
        if end <= 5:
            runs.append(
                {
                    "motion_id": motion_id,
                    "batch_id": batch_id,
                    "stage": "tracking",
                    "attempt": 1,
                    "state": "succeeded",
                    "not_before": now,
                    "created_at": now,
                    "metrics": {"mpjpe_deg": 2 + k % 5},
                    "outputs": {},
                }
            )
        states.append(
            (
                motion_id,
                "accepted" if end <= 5 else "rejected",
                None if end <= 5 else ("semantic_gate" if end < 8 else "geometric_gate"),
            )
        )
    with db.session() as s:
        s.execute(insert(StageRun), runs)
        s.execute(
            update(Motion),
            [  # ORM bulk update by primary key
                {
                    "id": motion_id,
                    "state": state,
                    "end_stage": end_stage,
                    "reason": None if state == "accepted" else "score 0.80 below threshold",
                }
                for motion_id, state, end_stage in states
            ],
        )


def _latency(client: TestClient, path: str, n: int) -> tuple[float, float]:
    samples = []
    for _ in range(n):
        t0 = time.perf_counter()
        assert client.get(path).status_code == 200
        samples.append(1000 * (time.perf_counter() - t0))
    samples.sort()
    return statistics.median(samples), samples[int(0.99 * (len(samples) - 1))]


def bench_api(home: Path, motions: int) -> None:
    services = _services(home)
    t0 = time.perf_counter()
    _seed_bulk(services.db, motions)
    print(f"seeded {motions:,} motions with their stage runs in {time.perf_counter() - t0:.1f} s")
    client = TestClient(create_app(services))
    for path, n in [
        ("/api/v1/motions?limit=50", 200),
        ("/api/v1/motions?state=rejected&limit=50", 200),
        ("/api/v1/motions?cursor=50000&limit=50", 200),
        ("/api/v1/stats", 30),
        ("/api/v1/stats?batch_id=1", 30),
    ]:
        p50, p99 = _latency(client, path, n)
        print(f"GET {path:<42} p50 {p50:7.1f} ms   p99 {p99:7.1f} ms   (n={n}, {motions:,} motions, SQLite)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--prompts", type=int, default=10_000)
    parser.add_argument("--transitions-motions", type=int, default=300)
    parser.add_argument("--motions", type=int, default=100_000)
    args = parser.parse_args()
    configure_logging("WARNING")
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    print(f"machine: {platform.node()} {platform.processor() or platform.machine()}, commit {commit}")
    with tempfile.TemporaryDirectory() as a, tempfile.TemporaryDirectory() as b, tempfile.TemporaryDirectory() as c:
        bench_submit(Path(a), args.prompts)
        bench_dispatcher(Path(b), args.transitions_motions)
        bench_api(Path(c), args.motions)


if __name__ == "__main__":
    main()
