"""The universal tracker's recipe on a machine without the control plane's packages (the GPU machine): one call of
a resumable run (the same as ``unimo tracker train``), then the policy as it stands judged zero-shot on the six
shared mocap clips (evaluation only, never trained on); the curve and that table to JSON.

    python bench/universal.py --minutes 7 --device cuda --workers 16 --state out/state.pt --out out/universal.pt
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

from shared_data import MOCAP  # bench/shared_data.py, beside this script
from tracking import header  # bench/tracking.py

import pipeline  # noqa: F401  (picks the GL backend before mujoco loads)
from pipeline.devices import resolve_device
from pipeline.motion.formats.ai4animation import read_ai4animation
from pipeline.robot.model import load_robot
from pipeline.tracking.universal import UniversalSettings, train_universal


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--settings", type=Path)
    ap.add_argument("--programs", type=int)
    ap.add_argument("--worlds", type=int)
    ap.add_argument("--iterations", type=int)
    ap.add_argument("--minutes", type=float, help="this call's share of the run, the corpus included")
    ap.add_argument("--state", type=Path, default=Path("runs/universal/state.pt"))
    ap.add_argument("--out", type=Path, default=Path("runs/universal/universal.pt"))
    ap.add_argument("--device", default="auto")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--corpus-cache", type=Path, help="folder where the corpus is kept between calls")
    a = ap.parse_args()
    device = resolve_device(a.device)
    print(header(device), flush=True)
    settings = UniversalSettings.load(a.settings, a.programs, a.worlds, a.iterations)

    def report(it: int, total: int, point: dict | None) -> None:
        if point is not None:
            figures = {k: round(v, 3) for k, v in point.items() if isinstance(v, float)}
            print(f"iteration {it}/{total}: {figures}", flush=True)

    say = lambda message: print(message, flush=True)  # noqa: E731
    run = train_universal(
        load_robot("go2"), settings, a.state, a.out, a.minutes, device, a.workers, say, report, a.corpus_cache
    )
    t = run.trainer
    print(f"{'done' if run.done else 'stopped'} at iteration {t.iteration} of {settings.iterations}, {t.seconds:.0f} s")
    mocap = [replace(read_ai4animation(p), name=f"mocap:{p.stem}") for p in sorted(MOCAP.glob("*.txt"))
             if p.name != "LICENSE.txt"]  # fmt: skip
    rows = t.zero_shot(mocap) if mocap else []
    for row in rows:
        verdict = "accepted" if row["accepted"] else "rejected"
        print(f"zero-shot {row['name']:18s} {verdict} MPJPE {row['mpjpe_deg']:.1f}° MRPE {row['mrpe_cm']:.1f} cm  "
              f"{row['reason'][:90]}")  # fmt: skip
    if a.json:
        a.json.write_text(json.dumps({"header": header(device), "curve": run.curve, "mocap_zero_shot": rows}, indent=2))


if __name__ == "__main__":
    main()
