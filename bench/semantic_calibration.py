"""Calibrating the semantic gate's built-in embedder (or CLIP with --clip WEIGHTS) on measured pairs.

Sim clips from prompts (seed 2000+); for each, the source video's every 4th frame is compared with
re-renders of
- positives: the true trajectory with extraction-sized errors (and, with --model, the trajectory our
  extraction actually recovers);
- negatives: another clip's trajectory, the trajectory 0.5 s late, left and right legs swapped, a
  frozen standing pose — kept when it moves the landmarks ≥ --wrong-px on average (else it is not wrong).
Prints the similarity of each kind, ROC AUC and the threshold with its pass rates.

    .venv/bin/python bench/semantic_calibration.py [--clips 16] [--model KEYPOINTS.pt] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import tempfile
from pathlib import Path

import numpy as np

import pipeline  # noqa: F401
from pipeline.extraction.extract import extract
from pipeline.extraction.keypoints import KeypointDetector
from pipeline.gates import calibration as cal
from pipeline.gates.embedders import ClipEmbedder, SilhouetteEmbedder
from pipeline.gates.semantic import frame_similarity, rerender
from pipeline.generation.backend import SimGenerator
from pipeline.generation.video_io import read_clip
from pipeline.motion.formats import read_motions
from pipeline.prompts.grammar import GrammarProposer
from pipeline.robot.model import load_robot


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--clips", type=int, default=16)
    parser.add_argument("--stride", type=int, default=4)
    parser.add_argument("--wrong-px", type=float, default=8.0)
    parser.add_argument("--model", type=Path, help="keypoint checkpoint: add real extractions as positives")
    parser.add_argument("--clip", type=Path, help="calibrate a CLIP image encoder from this local directory")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    robot = load_robot("go2")
    camera = robot.canonical_camera
    embedder = ClipEmbedder(args.clip) if args.clip else SilhouetteEmbedder()
    detector = KeypointDetector(args.model) if args.model else None
    rng = np.random.default_rng(0)
    scores: dict[str, list[float]] = {}
    skipped: dict[str, int] = {}
    proposals = GrammarProposer().propose(args.clips, seed=2000)
    with tempfile.TemporaryDirectory() as tmp:
        made = [
            SimGenerator(robot).generate(p, None, camera, 2000 + i, Path(tmp) / f"c{i}")
            for i, p in enumerate(proposals)
        ]
        truths = [read_motions(m.truth)[0].states for m in made]
        for i, clip in enumerate(made):
            frames = read_clip(clip.video, clip.meta)
            truth = truths[i]
            picked = np.arange(0, len(frames), args.stride)
            candidates = {
                "positive: exact": truth,
                "positive: 2° / 1 cm error": cal.extraction_like(truth, rng, 2.0, 0.01),
                "positive: 5° / 2 cm error": cal.extraction_like(truth, rng, 5.0, 0.02),
            }
            if detector is not None:
                candidates["positive: extracted"] = extract(robot, detector, clip.video, clip.meta).fit.frame_states
            for name, states in cal.negatives(truth, truths[(i + 1) % len(truths)], clip.meta.fps).items():
                if cal.landmark_displacement(robot, camera, states[picked], truth[picked]) < args.wrong_px:
                    skipped[name] = skipped.get(name, 0) + 1
                    continue
                candidates[f"negative: {name}"] = states
            for name, states in candidates.items():
                rendered, background = rerender(robot, states[picked], camera)
                similarity = frame_similarity(embedder, frames[picked], rendered, background)
                scores.setdefault(name, []).append(float(similarity.mean()))
            print(f"clip {i + 1}/{len(made)}: {proposals[i].text[:60]}", flush=True)
    positives = np.concatenate([v for k, v in scores.items() if k.startswith("positive")])
    negatives = np.concatenate([v for k, v in scores.items() if k.startswith("negative")])
    calibration = cal.calibrate(positives, negatives)
    print(f"\nembedder {embedder.name}, commit {commit}, {args.clips} clips, every {args.stride}th frame")
    print(f"{'pairs':32s} {'n':>3s} {'mean':>6s} {'min':>6s} {'max':>6s} {'pass@thr':>8s}")
    for name, values in scores.items():
        v = np.array(values)
        passed = (v >= calibration.threshold).mean()
        print(f"{name:32s} {len(v):3d} {v.mean():6.3f} {v.min():6.3f} {v.max():6.3f} {100 * passed:7.0f}%")
    print(f"negatives not wrong enough to count (< {args.wrong_px:g} px mean landmark shift): {skipped}")
    print(
        f"ROC AUC {calibration.auc:.3f}; threshold {calibration.threshold:.3f}: positives pass "
        f"{100 * calibration.true_pass_rate:.0f} %, negatives pass {100 * calibration.false_pass_rate:.0f} %"
    )
    if args.json:
        args.json.write_text(json.dumps({"scores": scores, "calibration": calibration.__dict__}, indent=2))


if __name__ == "__main__":
    main()
