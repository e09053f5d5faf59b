"""Sim-to-sim: the exported policy, as a robot would run it, in plain MuJoCo (not mujoco_warp).

Only ``policy.onnx`` and ``policy.json`` are used: the observation is built from the layout the json gives,
the ONNX runs one observation at a time, and the PD torque is computed here, outside the simulator,
clipped to the motors' torque-speed envelope (the limits in the json), at the simulator's rate. The errors
are measured as the gate measures them, so they can be set beside the ones it recorded; the tracking stage
accepts a motion only when this replay of what it publishes stays within the gate's absolute limits.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import onnxruntime
import torch

from pipeline import rotations as rot
from pipeline.gates.decision import GateDecision
from pipeline.motion import Motion
from pipeline.motion.kinematics import body_trajectory
from pipeline.motion.resample import resample
from pipeline.motion.velocity import joint_velocity
from pipeline.robot.kinematics import mujoco_body_poses
from pipeline.robot.model import Robot
from pipeline.robot.motors import torque_bounds
from pipeline.tracking import terms
from pipeline.tracking.criteria import LABELS, TrackingCriteria
from pipeline.tracking.env import future_term
from pipeline.tracking.reference import POLICY_FPS
from pipeline.tracking.sim import pd_model

SIM_DT = 0.005


@dataclass(frozen=True)
class Replay:
    steps: int  # policy steps played (the motion's length - 1 unless the robot fell over first)
    fell: bool
    mpjpe_deg: float
    mbpe_mm: float
    mrpe_cm: float
    mroe_deg: float


def _np(x: torch.Tensor) -> np.ndarray:
    return x.detach().cpu().numpy()


def replay(policy_dir: str | Path, robot: Robot, motion: Motion) -> Replay:
    """Play the motion with the policy in ``policy_dir`` on ``robot`` (any model of it: Menagerie's Go2 too)."""
    layout = json.loads((Path(policy_dir) / "policy.json").read_text())
    session = onnxruntime.InferenceSession(str(Path(policy_dir) / "policy.onnx"))
    input_name = session.get_inputs()[0].name
    act = layout["action"]
    if act["joints"] != list(robot.description.joints):
        raise ValueError("the policy was exported for another joint order")
    motion = resample(motion, POLICY_FPS) if abs(motion.fps - POLICY_FPS) > 1e-6 else motion
    ref = body_trajectory(motion, robot)
    ref_jv = joint_velocity(motion)
    model = pd_model(robot, SIM_DT)
    model.actuator_gainprm[:, 0], model.actuator_biasprm[:, :3] = 1.0, 0.0  # plain motors: torque = ctrl
    model.actuator_forcelimited[:] = 0
    data = mujoco.MjData(model)
    actuator_joint = [model.joint(int(model.actuator_trnid[a, 0])).name for a in range(model.nu)]
    column = [actuator_joint.index(j) for j in act["joints"]]
    kp, kd, trim = np.array(act["kp"]), np.array(act["kd"]), np.array(act["trim"])
    torque_max, speed_limit = np.array(act["torque_limits"]), np.array(act["velocity_limits"])
    default = np.array(act["default_joint_pos"])
    data.qpos[:] = robot.state_to_qpos(motion.states[0])
    data.qvel[robot.joint_dof_adr] = ref_jv[0]
    mujoco.mj_forward(model, data)
    decimation = round(layout["policy_dt"] / SIM_DT)
    anchor, terms_at = robot.anchor_index, layout["observation"]["terms"]
    last = np.zeros(len(column), dtype=np.float32)
    sums, steps, fell = np.zeros(4), 0, False
    for t in range(motion.num_frames - 1):
        state = robot.qpos_to_state(data.qpos)
        q, qd = data.qpos[robot.joint_qpos_adr], data.qvel[robot.joint_dof_adr]
        root = robot.root_qpos_adr
        lin_w = data.qvel[root : root + 3]
        ang_b = data.qvel[root + 3 : root + 6]
        poses = _poses(robot, state)
        ref_t = terms.Bodies(torch.as_tensor(ref.pos[t : t + 1]), torch.as_tensor(ref.quat[t : t + 1]))
        anchor_pos, anchor_ori = terms.anchor_in_robot_frame(poses, ref_t, anchor)
        parts = {
            "reference_joint_pos": motion.joint_pos[t], "reference_joint_vel": ref_jv[t],
            "reference_anchor_pos_b": _np(anchor_pos[0]), "reference_anchor_ori_b": _np(anchor_ori[0]),
            "base_lin_vel_b": rot.np_apply(rot.rotate_inverse, state[3:7], lin_w), "base_ang_vel_b": ang_b,
            "joint_pos_rel": q - default, "joint_vel": qd, "last_action": last,
        }  # fmt: skip
        for k in layout["observation"].get("future_frames", []):
            ahead = min(t + k, motion.num_frames - 1)
            span = slice(ahead, ahead + 1)
            ref_ahead = terms.Bodies(torch.as_tensor(ref.pos[span]), torch.as_tensor(ref.quat[span]))
            joints = torch.as_tensor(motion.joint_pos[span], dtype=ref_ahead.pos.dtype)
            parts[future_term(k)] = _np(terms.reference_ahead(poses, ref_ahead, joints, anchor)[0])
        obs = np.zeros(layout["observation"]["size"], dtype=np.float32)
        for name, (lo, hi) in terms_at.items():
            obs[lo:hi] = parts[name]
        (action,) = session.run(None, {input_name: obs[None]})
        last = action[0].astype(np.float32)
        offset = motion.joint_pos[min(t + 1, motion.num_frames - 1)] if act["offset"] == "reference" else default
        target = offset + trim + act["action_scale"] * last
        for _ in range(decimation):
            q, qd = data.qpos[robot.joint_qpos_adr], data.qvel[robot.joint_dof_adr]
            lo, hi = torque_bounds(torque_max, qd, speed_limit, robot.description.motors)
            data.ctrl[column] = np.clip(kp * (target - q) - kd * qd, lo, hi)
            mujoco.mj_step(model, data)
        state = robot.qpos_to_state(data.qpos)
        poses = _poses(robot, state)
        ref_next = terms.Bodies(torch.as_tensor(ref.pos[t + 1 : t + 2]), torch.as_tensor(ref.quat[t + 1 : t + 2]))
        rel_pos, _ = terms.relative_targets(poses, ref_next, anchor)
        sums += [
            np.abs(motion.joint_pos[t + 1] - state[7:]).mean(),
            float((rel_pos - poses.pos).norm(dim=-1).mean()),
            float(np.linalg.norm(ref.pos[t + 1, anchor] - poses.pos[0, anchor].numpy())),
            float(rot.angle_between(torch.as_tensor(ref.quat[t + 1, anchor]), poses.quat[0, anchor])),
        ]
        steps += 1
        up = rot.np_apply(rot.rotate_inverse, state[3:7], np.array([0.0, 0.0, -1.0]))
        if up[2] > -0.5:  # on its side or worse: it fell
            fell = True
            break
    mean = sums / max(steps, 1)
    return Replay(
        steps, fell, math.degrees(mean[0]), float(1000 * mean[1]), float(100 * mean[2]), math.degrees(mean[3])
    )


def judge_replay(replay: Replay, criteria: TrackingCriteria, path_m: float) -> GateDecision:
    """The exported policy, replayed, must stay up and within the gate's absolute limits on the mean errors."""
    errors = {name: getattr(replay, name) for name in ("mpjpe_deg", "mbpe_mm", "mrpe_cm", "mroe_deg")}
    scores = {f"sim2sim_{k}": v for k, v in errors.items()} | {"sim2sim_fell": float(replay.fell)}
    if replay.fell:
        return GateDecision(False, scores, f"the exported policy, replayed in MuJoCo, fell after {replay.steps} steps")
    limits = criteria.limits(path_m, None)
    over = [k for k, v in errors.items() if v > limits[k]]
    if over:
        (label, unit), name = LABELS[over[0]], over[0]
        return GateDecision(
            False, scores,
            f"the exported policy, replayed in MuJoCo: {label} {errors[name]:.1f}{unit} > {limits[name]:.1f}{unit}",
        )  # fmt: skip
    return GateDecision(True, scores)


def _poses(robot: Robot, state: np.ndarray) -> terms.Bodies:
    pos, quat = mujoco_body_poses(robot, state)
    return terms.Bodies(torch.as_tensor(pos), torch.as_tensor(quat))
