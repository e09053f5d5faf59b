"""Policies for deployment: one self-contained ONNX file (observation normalisation and every weight inside)
and the layout beside it (``policy.json``: observation terms, how an action becomes PD targets, gains)."""

from __future__ import annotations

import json
from pathlib import Path

import onnx
from rsl_rl.runners import OnPolicyRunner

from pipeline.robot.model import Robot
from pipeline.tracking.env import TrackingEnv


def observation_layout(env: TrackingEnv, robot: Robot) -> dict:
    d = robot.description
    offsets, at = {}, 0
    for name, size in env.observation_sizes().items():
        offsets[name] = [at, at + size]
        at += size
    offset = (
        "reference_joint_pos of the next reference frame"
        if env.cfg.action_offset == "reference"
        else ("default_joint_pos")
    )
    return {
        "robot": d.name,
        "observation": {
            "size": at,
            "terms": offsets,
            "frames": "anchor = root body; *_b terms in its frame",
            # reference_ahead_K: the reference K policy steps ahead (the last frame past the end): its joints,
            # then its anchor's position (3) and orientation (6D) from the robot's anchor now
            "future_frames": list(env.cfg.future_frames),
        },
        "action": {
            "size": env.num_actions,
            "joints": list(d.joints),
            "offset": env.cfg.action_offset,
            "target": f"{offset} + trim + action_scale * action (PD position control)",
            "trim": env.trim.tolist(),  # rad: what the PD sags standing under the robot's weight
            "action_scale": d.tracking.action_scale,
            "default_joint_pos": list(d.default_pose.joints),
            "kp": list(d.kp),
            "kd": list(d.kd),
            "torque_limits": env.sim.torque_max.tolist(),
            "velocity_limits": list(d.motors.velocity_limits),
            "full_torque_speed_share": d.motors.full_torque_speed_share,
        },
        "policy_dt": env.dt,
        "reference_fps": 50.0,
    }


def export_policy(runner: OnPolicyRunner, env: TrackingEnv, robot: Robot, out_dir: str | Path) -> Path:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    runner.export_policy_to_onnx(str(out_dir), "policy.onnx")
    onnx_path = out_dir / "policy.onnx"
    # torch's exporter may put the weights in a policy.onnx.data beside it: fold them in, one file to ship.
    model = onnx.load(str(onnx_path), load_external_data=True)
    onnx.save_model(model, str(onnx_path), save_as_external_data=False)
    for extra in out_dir.glob("policy.onnx.data"):
        extra.unlink()
    (out_dir / "policy.json").write_text(json.dumps(observation_layout(env, robot), indent=2))
    return onnx_path
