"""The alignment gate on motions whose program we know (printed, and with --json written):

- ``choreographed``: random programs the recogniser's corpus never drew (seed 999), performed with takes of
  their own, clean and with extraction-like noise;
- ``extracted``: prompts of the grammar proposer (seed 3000+) filmed by the ``sim`` generator in the mesh look
  and extracted by the real extraction stage (default fit, and the quick preset's half-resolution clip and
  shorter fit) — what the gate sees in ``unimo run``.

For every motion the gate judges the prompt it was made from (a rejection is a false reject) and each prompt
defect that applies (``pipeline.alignment.prompt_defects``: a pass is a false accept); recall per family.

    .venv/bin/python bench/alignment.py [--checkpoint PATH] [--programs 100] [--clips 8] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

import pipeline  # noqa: F401
from pipeline.alignment.corpus import Augmentation, augment, frame_labels
from pipeline.alignment.decode import decode, summarise
from pipeline.alignment.gate import AlignmentSettings, alignment_gate
from pipeline.alignment.prompt_defects import PROMPT_DEFECTS
from pipeline.alignment.recogniser import Recogniser
from pipeline.alignment.weights import DEFAULT_RECOGNISER
from pipeline.extraction.extract import extract
from pipeline.extraction.fitting import FitSettings
from pipeline.extraction.keypoints import KeypointDetector
from pipeline.extraction.weights import DEFAULT_CHECKPOINT
from pipeline.generation.backend import SimGenerator
from pipeline.generation.choreography import Choreographer
from pipeline.motion import Motion
from pipeline.prompts.grammar import GrammarProposer
from pipeline.prompts.programs import random_program
from pipeline.prompts.proposal import Proposal
from pipeline.robot.model import load_robot
from services.presets import PRESETS

JUDGE_COUNTS = AlignmentSettings().judge_counts  # the default; the '+ counts' rows judge them too


def judge(rec: Recogniser, motion: Motion, program, rng: np.random.Generator) -> dict:
    seen = decode(rec.probabilities(motion))
    row = {
        "asked": summarise(program),
        "seen": seen.summary(),
        "good_passed": alignment_gate(Proposal.of(program), seen, JUDGE_COUNTS).passed,
        "good_passed_counting": alignment_gate(Proposal.of(program), seen, judge_counts=True).passed,
    }
    for family, defect in PROMPT_DEFECTS.items():
        wrong = defect(program, rng)
        if wrong is not None:  # True: the defect was caught
            row[family] = not alignment_gate(Proposal.of(wrong), seen, JUDGE_COUNTS).passed
            row[f"{family}_counting"] = not alignment_gate(Proposal.of(wrong), seen, judge_counts=True).passed
    return row


def tables(name: str, rows: list[dict]) -> dict:
    return {"default": table(name, rows), "judging_counts": table(name + " + counts", rows, "_counting")}


def table(name: str, rows: list[dict], suffix: str = "") -> dict:
    out = {"motions": len(rows), "false_reject_rate": float(np.mean([not r["good_passed" + suffix] for r in rows]))}
    for family in PROMPT_DEFECTS:
        caught = [r[family + suffix] for r in rows if family + suffix in r]
        out[f"recall_{family}"] = float(np.mean(caught)) if caught else None
        out[f"n_{family}"] = len(caught)
    recalls = [out[f"recall_{f}"] for f in PROMPT_DEFECTS if out[f"recall_{f}"] is not None]
    print(
        f"{name:34s} {len(rows):5d} {100 * out['false_reject_rate']:8.1f} %  "
        + "  ".join(
            f"{f}: {100 * out[f'recall_{f}']:5.1f} % of {out[f'n_{f}']:3d}"
            if out[f"recall_{f}"] is not None
            else f"{f}: —"
            for f in PROMPT_DEFECTS
        )
        + (f"  (min recall {100 * min(recalls):.1f} %)" if recalls else "")
    )
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--checkpoint", type=Path, default=DEFAULT_RECOGNISER)
    parser.add_argument("--programs", type=int, default=100, help="choreographed held-out programs")
    parser.add_argument("--clips", type=int, default=8, help="sim clips through the real extraction, per setting")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    print(f"machine: {platform.node()} ({os.cpu_count()} CPUs), torch {torch.__version__}, commit {commit}")
    print(f"recogniser: {args.checkpoint} ({torch.load(args.checkpoint, weights_only=True)['recipe']})")
    robot = load_robot("go2")
    rec = Recogniser.load(args.checkpoint)
    rng = np.random.default_rng(999)
    results: dict[str, dict] = {}
    failures: list[str] = []
    print(f"{'set':34s} {'n':>5s} {'false rej':>10s}  recall per prompt defect")

    choreographer = Choreographer(robot)
    clean, noisy = [], []
    for _ in range(args.programs):
        program = random_program(rng)
        chor = choreographer(Proposal.of(program), seed=int(rng.integers(2**31)))
        clean.append(judge(rec, chor.motion, program, rng))
        motion, _ = augment(chor.motion, frame_labels(chor), rng, Augmentation())
        noisy.append(judge(rec, motion, program, rng))
    results["choreographed"] = tables("choreographed, clean", clean)
    results["choreographed_noisy"] = tables("choreographed, noisy", noisy)
    failures += [f"choreographed: asked {r['asked']}; saw {r['seen']}" for r in clean if not r["good_passed"]]

    detector = KeypointDetector(DEFAULT_CHECKPOINT)
    quick = PRESETS["quick"]["stages"]
    settings = {
        "extracted (default)": (1.0, FitSettings()),
        "extracted (quick preset)": (
            quick["generating"]["resolution_scale"],
            replace(FitSettings(), **quick["extracting"]["fit"]),
        ),
    }
    proposals = GrammarProposer().propose(args.clips, seed=3000)
    generator = SimGenerator(robot)
    with tempfile.TemporaryDirectory() as tmp:
        for name, (scale, fit) in settings.items():
            camera = robot.canonical_camera.scaled(scale)  # as the generating stage scales it
            rows, t0 = [], time.perf_counter()
            for i, proposal in enumerate(proposals):
                made = generator.generate(proposal, None, camera, 3000 + i, Path(tmp) / f"{name}{i}")
                motion = extract(robot, detector, made.video, made.meta, fit, "cpu").fit.motion
                rows.append(judge(rec, motion, proposal.program(), rng))
            results[name] = tables(name, rows)
            results[name]["seconds_per_clip"] = (time.perf_counter() - t0) / max(1, len(rows))
            failures += [f"{name}: asked {r['asked']}; saw {r['seen']}" for r in rows if not r["good_passed"]]
    if failures:
        print("false rejects:")
        for f in failures:
            print("  " + f)
    if args.json:
        args.json.write_text(json.dumps({"commit": commit, "results": results, "false_rejects": failures}, indent=2))


if __name__ == "__main__":
    main()
