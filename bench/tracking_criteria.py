"""Calibrate the tracking gate's criteria (pipeline/tracking/criteria.py) on choreographed clips (our own):

- standing still (PD about the default pose) through each clip, judged by the criteria: it must fail on
  every clip that moves, and pass on a standing clip;
- the untrained policy (action 0: PD towards the reference's next joints, trimmed) over the gate's 16
  randomised episodes, judged: what an honest CPU budget can accept without training.

    .venv/bin/python bench/tracking_criteria.py [--episodes 16] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

import pipeline  # noqa: F401
from pipeline.generation.choreography import Choreographer
from pipeline.motion import Motion
from pipeline.prompts.proposal import parse_prompt
from pipeline.robot.model import load_robot
from pipeline.tracking.config import EnvConfig
from pipeline.tracking.criteria import ERRORS, WORST_SECOND, TrackingCriteria, judge
from pipeline.tracking.env import TrackingEnv
from pipeline.tracking.evaluate import evaluate
from pipeline.tracking.trainer import standing_errors

CLIPS = [
    "sit down", "bow", "rear up", "turn around", "walk forward", "wave your left paw", "trot in place",
    "nod twice", "jump", "lie down", "look around", "sway", "tilt your head to the right", "stomp your right paw",
    "side step to the left", "play bow",
]  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=TrackingCriteria.episodes)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    print(f"commit {subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], capture_output=True, text=True).stdout}")
    robot = load_robot("go2")
    choreographer = Choreographer(robot)
    motions = [replace(choreographer(parse_prompt(t), seed=0).motion, name=t) for t in CLIPS]
    motions.append(Motion(np.repeat(robot.default_state()[None], 200, 0), 50.0, name="stand still"))
    config, criteria = EnvConfig(envs_per_motion=args.episodes), TrackingCriteria(episodes=args.episodes)
    standing = standing_errors(robot, motions, config, "cpu")
    env = TrackingEnv(robot, motions, config.evaluation(args.episodes), "cpu", seed=1)
    untrained = evaluate(env, [lambda obs: torch.zeros(obs.shape[0], env.num_actions)] * len(motions))
    rows = []
    print(f"{'clip':28s} {'standing still, worst second: ' + ' / '.join(ERRORS):60s} verdict  untrained policy")
    for m, still, ev, path in zip(motions, standing, untrained, env.ref.path_length, strict=True):
        still_verdict = judge([dict(still, completed=1.0)], criteria, path, still)
        policy_verdict = judge(list(ev.episodes), criteria, path, still)
        errors = " / ".join(f"{still[WORST_SECOND[k]]:.1f}" for k in ERRORS)
        print(f"{m.name:28s} {errors:60s} {'PASSES' if still_verdict.accepted else 'fails':8s} "
              f"{'accepted' if policy_verdict.accepted else 'rejected: ' + policy_verdict.reason[:70]}")  # fmt: skip
        rows.append({
            "clip": m.name, "standing": still, "standing_accepted": still_verdict.accepted,
            "untrained": ev.summary(), "untrained_accepted": policy_verdict.accepted, "reason": policy_verdict.reason,
        })  # fmt: skip
    moving = [r for r in rows if r["clip"] != "stand still"]
    fails = sum(not r["standing_accepted"] for r in moving)
    accepted = sum(r["untrained_accepted"] for r in rows)
    print(f"standing still fails on {fails} of {len(moving)} moving clips; untrained policy: {accepted} of {len(rows)}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
