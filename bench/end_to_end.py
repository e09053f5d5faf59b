"""End-to-end throughput of the whole pipeline on the embedded defaults (`unimo run`), and where the
time goes: motions per hour (wall clock), each stage's share of the summed stage-run time, and the wall time
with at least one of its runs going ("busy"). Packed runs (tracking's tries, extraction's clips) each count their
pack's whole time in the sum, so a packed stage's sum overstates what it holds; its busy time does not.

    .venv/bin/python bench/end_to_end.py [--prompts 4] [--quick] [--settings F.json] [--deadline S] [--json out.json]
                                         [--keep-db unimo.db]

With --deadline the run is interrupted (as Ctrl-C would) after S seconds and the figures cover the motions
that had ended by then, so a machine lent for a fixed time still yields a figure.

On a GPU host, give the GPU stages their share with UNIMO_STAGE_RESOURCES (bench/gpu_figures.sh e2e).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from sqlalchemy import create_engine, text

from services.lifecycle import TERMINAL, MotionState


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--prompts", type=int, default=4)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--settings", type=Path, help="batch settings (stage settings such as tracking envs)")
    parser.add_argument("--deadline", type=float, help="interrupt the run after this many seconds")
    parser.add_argument("--json", type=Path)
    parser.add_argument("--keep-db", type=Path, help="copy the run's database (every stage run) here")
    args = parser.parse_args()
    repo = Path(__file__).resolve().parents[1]
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=repo
    ).stdout.strip()
    with tempfile.TemporaryDirectory() as home:
        env = {**os.environ, "UNIMO_HOME": home}
        cmd = [sys.executable, "-m", "api.cli.main", "run", "--prompts", str(args.prompts)]
        cmd += (["--quick"] if args.quick else []) + (["--settings", str(args.settings)] if args.settings else [])
        t0 = time.perf_counter()
        run = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, cwd=repo)
        interrupted = False
        try:
            run.wait(timeout=args.deadline)
            wall = time.perf_counter() - t0
            if run.returncode != 0:
                sys.exit(f"unimo run failed with exit status {run.returncode}")
        except subprocess.TimeoutExpired:
            wall, interrupted = time.perf_counter() - t0, True
            run.send_signal(signal.SIGINT)  # `unimo run` stops its dispatcher and keeps the batch's state
            try:
                run.wait(timeout=60)
            except subprocess.TimeoutExpired:
                run.kill()  # the database keeps what had ended; the figures need nothing else
                run.wait()
        engine = create_engine(f"sqlite:///{home}/unimo.db")
        with engine.connect() as conn:
            runs = conn.execute(text("SELECT stage, started_at, finished_at FROM stage_runs")).all()
            states = dict(conn.execute(text("SELECT state, count(*) FROM motions GROUP BY state")).all())
        engine.dispose()
        if args.keep_db:
            shutil.copyfile(f"{home}/unimo.db", args.keep_db)
    ended = sum(n for state, n in states.items() if state in TERMINAL)
    summed: dict[str, float] = defaultdict(float)
    spans: dict[str, list[tuple[float, float]]] = defaultdict(list)
    for stage, started, finished in runs:
        if started and finished:
            summed[stage] += (_t(finished) - _t(started)).total_seconds()
            spans[stage].append((_t(started).timestamp(), _t(finished).timestamp()))
    walls = {stage: _union(s) for stage, s in spans.items()}
    total = sum(summed.values())
    motions = sum(states.values())
    cut = f", stopped at the {args.deadline:.0f} s deadline with {ended} ended" if interrupted else ""
    settings = ("quick" if args.quick else "default") + (f" + {args.settings.name}" if args.settings else "")
    card = _card()
    print(f"machine {platform.node()} ({os.cpu_count()} CPUs{', ' + card if card else ''}), commit {commit}, "
          f"{settings} settings, stage resources {os.environ.get('UNIMO_STAGE_RESOURCES', 'default')}")  # fmt: skip

    accepted = states.get(MotionState.ACCEPTED.value, 0)
    print(f"{motions} motions ({states}) in {wall:.0f} s wall{cut}: {3600 * ended / wall:.0f} motions/hour ended, "
          f"{3600 * accepted / wall:.0f} accepted")  # fmt: skip
    for stage, seconds in sorted(summed.items(), key=lambda kv: -kv[1]):
        share = 100 * seconds / total
        print(f"  {stage:15s} {seconds:7.1f} s  {share:5.1f} %   busy {walls[stage]:6.1f} s of the wall")
    if args.json:
        args.json.write_text(
            json.dumps(
                {
                    "wall_s": wall,
                    "states": states,
                    "ended": ended,
                    "accepted": accepted,
                    "stage_seconds": summed,
                    "stage_busy_wall_s": walls,
                    "card": card,
                },
                indent=2,
            )
        )


def _card() -> str:
    import torch

    return torch.cuda.get_device_name() if torch.cuda.is_available() else ""


def _union(spans: list[tuple[float, float]]) -> float:
    """Seconds covered by at least one of the (start, end) spans."""
    covered, reach = 0.0, float("-inf")
    for start, end in sorted(spans):
        covered += max(0.0, end - max(start, reach))
        reach = max(reach, end)
    return covered


def _t(value):
    from datetime import datetime

    return value if isinstance(value, datetime) else datetime.fromisoformat(str(value))


if __name__ == "__main__":
    main()
