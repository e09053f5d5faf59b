"""Policies for deployment: ONNX (observation normalisation included) and the layout beside it."""

from __future__ import annotations

import json
from pathlib import Path

from rsl_rl.runners import OnPolicyRunner

from pipeline.robot.model import Robot
from pipeline.tracking.env import OBSERVATION_LAYOUT, TrackingEnv


def observation_layout(env: TrackingEnv, robot: Robot) -> dict:
    d = robot.description
    sizes = env.observation_sizes()
    offsets, at = {}, 0
    for name, _ in OBSERVATION_LAYOUT:
        offsets[name] = [at, at + sizes[name]]
        at += sizes[name]
    return {
        "robot": d.name,
        "observation": {"size": at, "terms": offsets, "frames": "anchor = root body; *_b terms in its frame"},
        "action": {
            "size": env.num_actions,
            "joints": list(d.joints),
            "target": "default_joint_pos + action_scale * action (PD position control)",
            "action_scale": d.tracking.action_scale,
            "default_joint_pos": list(d.default_pose.joints),
            "kp": list(d.kp),
            "kd": list(d.kd),
        },
        "policy_dt": env.dt,
        "reference_fps": 50.0,
    }


def export_policy(runner: OnPolicyRunner, env: TrackingEnv, robot: Robot, out_dir: str | Path) -> Path:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    runner.export_policy_to_onnx(str(out_dir), "policy.onnx")
    (out_dir / "policy.json").write_text(json.dumps(observation_layout(env, robot), indent=2))
    return out_dir / "policy.onnx"
