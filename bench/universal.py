"""The universal tracker's recipe on a machine without the control plane's packages (the GPU machine): one call of
a resumable run, its evaluation curve to JSON. The same as ``unimo tracker train``.

    python bench/universal.py --minutes 7 --device cuda --workers 16 --state out/state.pt --out out/universal.pt
"""

from __future__ import annotations

import argparse
import json
import platform
import shutil
import subprocess
from pathlib import Path

import torch

import pipeline  # noqa: F401  (picks the GL backend before mujoco loads)
from pipeline.devices import resolve_device
from pipeline.robot.model import load_robot
from pipeline.tracking.universal import UniversalSettings, train_universal


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--settings", type=Path)
    ap.add_argument("--programs", type=int)
    ap.add_argument("--worlds", type=int)
    ap.add_argument("--iterations", type=int)
    ap.add_argument("--minutes", type=float)
    ap.add_argument("--state", type=Path, default=Path("runs/universal/state.pt"))
    ap.add_argument("--out", type=Path, default=Path("runs/universal/universal.pt"))
    ap.add_argument("--device", default="auto")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    git = shutil.which("git")  # the GPU machine may have none
    commit = ""
    if git:
        commit = subprocess.run([git, "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    device = resolve_device(a.device)
    card = torch.cuda.get_device_name() if device == "cuda" else platform.processor() or "cpu"
    print(f"commit {commit or '?'}, {card}, torch {torch.__version__}", flush=True)
    settings = UniversalSettings.load(a.settings, a.programs, a.worlds, a.iterations)

    def report(it: int, total: int, point: dict | None) -> None:
        if point is not None:
            figures = {k: round(v, 3) for k, v in point.items() if isinstance(v, float)}
            print(f"iteration {it}/{total}: {figures}", flush=True)

    run = train_universal(
        load_robot("go2"),
        settings,
        a.state,
        a.out,
        a.minutes,
        device,
        a.workers,
        lambda m: print(m, flush=True),
        report,
    )
    t = run.trainer
    print(f"{'done' if run.done else 'stopped'} at iteration {t.iteration} of {settings.iterations}, {t.seconds:.0f} s")
    if a.json:
        a.json.write_text(json.dumps({"commit": commit, "card": card, "curve": run.curve}, indent=2))


if __name__ == "__main__":
    main()
