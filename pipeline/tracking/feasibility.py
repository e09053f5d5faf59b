"""Before any training: is the reference something this robot can do at all?

Checks on the reference itself (50 Hz), each a physical law or a limit of the robot's description:

- joint speeds within the motors' limits (``motors.joint_velocity``);
- feet not through the floor, and no part of the robot through another (its collision geoms);
- a foot on the floor does not slide far along it (skating; a pivot's few centimetres are a foot's own);
- when all four feet are off the floor, and clearly so (higher than an extracted planted foot reads), the body
  falls as gravity says (no hovering), and it rises no higher than the robot can jump
  (``motors.max_jump_height_m``).

A reference that fails is rejected with the reason, without spending a GPU-second on it; one that passes
still has to be tracked by a policy to be accepted.
"""

from __future__ import annotations

import mujoco
import numpy as np
import torch

from pipeline.gates.decision import GateDecision
from pipeline.motion import Motion
from pipeline.motion.velocity import joint_velocity
from pipeline.robot.kinematics import ForwardKinematics
from pipeline.robot.model import Robot
from pipeline.tracking.criteria import FeasibilityLimits

GRAVITY = 9.81  # m/s²


def _runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) of every run of True."""
    edges = np.diff(np.concatenate([[0], flags.astype(int), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def check_reference(robot: Robot, motion: Motion, limits: FeasibilityLimits | None = None) -> GateDecision:
    """Every check, on ``motion`` at its own rate; the first failures give the reason, all scores are kept."""
    limits = limits or FeasibilityLimits()
    d, fps = robot.description, motion.fps
    states = torch.tensor(motion.states, dtype=torch.float64)
    fk = ForwardKinematics(robot, dtype=torch.float64)
    feet = fk.feet(states).numpy()  # (T, 4, 3)
    stand_z = float(fk.feet(torch.as_tensor(robot.default_state()))[:, 2].mean())
    checks = [
        _joint_speeds(robot, motion, limits),
        _floor(feet, stand_z, limits, fps),
        _skating(feet, stand_z, limits, fps, [f.name for f in d.feet]),
        _flight(feet, motion.states[:, 2], stand_z, float(robot.default_state()[2]), robot, limits, fps),
        _self_collision(robot, motion, limits),
    ]
    return GateDecision.combine(checks)


def _joint_speeds(robot: Robot, motion: Motion, limits: FeasibilityLimits) -> GateDecision:
    speed = np.abs(joint_velocity(motion))  # (T, J) rad/s
    allowed = np.asarray(robot.description.motors.velocity_limits) * limits.joint_speed_margin
    share = speed / allowed
    frame, joint = np.unravel_index(int(np.argmax(share)), share.shape)
    scores = {"max_joint_speed_share": float(share.max())}
    if share.max() > 1.0:
        name = robot.description.joints[joint]
        return GateDecision(
            False, scores,
            f"infeasible: {name} moves at {speed[frame, joint]:.1f} rad/s at {frame / motion.fps:.2f} s, beyond its "
            f"motor's {allowed[joint]:.1f} rad/s",
        )  # fmt: skip
    return GateDecision(True, scores)


def _floor(feet: np.ndarray, stand_z: float, limits: FeasibilityLimits, fps: float) -> GateDecision:
    depth = float(stand_z - feet[..., 2].min())
    scores = {"max_foot_depth_m": depth}
    if depth > limits.floor_penetration_m:
        frame = int(np.argmin(feet[..., 2].min(axis=1)))
        return GateDecision(
            False, scores, f"infeasible: a foot goes {100 * depth:.0f} cm into the floor at {frame / fps:.2f} s"
        )
    return GateDecision(True, scores)


def _self_collision(robot: Robot, motion: Motion, limits: FeasibilityLimits) -> GateDecision:
    """The deepest overlap of two of the robot's collision geoms that lasts ``self_contact_s`` (a brush of two
    legs in a turn is a touch; legs that pass through each other overlap for as long as they cross)."""
    model, data = robot.model, mujoco.MjData(robot.model)
    own = np.isin(model.geom_bodyid, robot.body_ids)
    stride = max(1, round(motion.fps / 25))  # 25 checks a second: a limb cannot pass through another faster
    frames = range(0, motion.num_frames, stride)
    depth = np.zeros(len(frames))
    where: list[tuple[int, int]] = []
    for i, frame in enumerate(frames):
        data.qpos[:] = robot.state_to_qpos(motion.states[frame])
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        deepest = (0.0, (0, 0))
        for c in data.contact[: data.ncon]:
            if own[c.geom1] and own[c.geom2] and -c.dist > deepest[0]:
                deepest = (-float(c.dist), (int(c.geom1), int(c.geom2)))
        depth[i] = deepest[0]
        where.append(deepest[1])
    span = max(1, round(limits.self_contact_s * motion.fps / stride))
    # The depth held for `span` checks in a row: the minimum over each window, at its deepest.
    held = np.array([depth[i : i + span].min() for i in range(max(1, len(depth) - span + 1))])
    worst = int(np.argmax(held))
    scores = {"max_self_penetration_m": float(held[worst])}
    if held[worst] > limits.self_penetration_m:
        i = worst + int(np.argmax(depth[worst : worst + span]))
        names = [model.body(model.geom_bodyid[g]).name for g in where[i]]
        return GateDecision(
            False, scores,
            f"infeasible: {names[0]} goes {100 * depth[i]:.0f} cm into {names[1]} at {frames[i] / motion.fps:.2f} s "
            "(the robot through itself)",
        )  # fmt: skip
    return GateDecision(True, scores)


def _skating(feet: np.ndarray, stand_z: float, limits: FeasibilityLimits, fps: float, names: list[str]) -> GateDecision:
    on_floor = feet[..., 2] <= stand_z + limits.contact_height_m  # (T, 4)
    step = np.zeros(on_floor.shape)
    step[1:] = np.linalg.norm(np.diff(feet[..., :2], axis=0), axis=-1)
    sliding = on_floor & np.concatenate([on_floor[:1], on_floor[:-1]]) & (step * fps > limits.skate_speed_m_s)
    worst = (0.0, 0, 0, 0)  # metres slid, foot, start, end
    for foot in range(feet.shape[1]):
        for start, end in _runs(sliding[:, foot]):
            distance = float(step[start:end, foot].sum())
            if distance > worst[0]:
                worst = (distance, foot, start, end)
    distance, foot, start, end = worst
    scores = {"max_slide_m": distance}
    if distance > limits.skate_max_m:
        speed = distance / ((end - start) / fps)
        return GateDecision(
            False, scores,
            f"infeasible: {names[foot]} slides {100 * distance:.0f} cm along the floor at {speed:.2f} m/s from "
            f"{start / fps:.2f} s (skating)",
        )  # fmt: skip
    return GateDecision(True, scores)


def _flight(
    feet: np.ndarray,
    root_z: np.ndarray,
    stand_z: float,
    stand_height: float,
    robot: Robot,
    limits: FeasibilityLimits,
    fps: float,
) -> GateDecision:
    lowest = feet[..., 2].min(axis=1) - stand_z  # (T,) the lowest foot above its standing height
    airborne = lowest > limits.contact_height_m
    need = max(3, round(limits.min_flight_s * fps))
    accel = np.zeros_like(root_z)
    accel[1:-1] = (root_z[2:] - 2 * root_z[1:-1] + root_z[:-2]) * fps**2
    rise = float(root_z.max() - stand_height)
    scores = {
        "max_rise_m": rise,
        "flight_s": float(airborne.sum() / fps),
        "flight_clearance_m": float(lowest.max(initial=0.0)),
    }
    ceiling = robot.description.motors.max_jump_height_m
    for start, end in _runs(airborne):
        if end - start < need or lowest[start:end].max() < limits.flight_clearance_m:
            continue
        inner = accel[start + 1 : end - 1]
        mean = float(inner.mean()) if inner.size else -GRAVITY
        if abs(mean + GRAVITY) > limits.ballistic_tolerance_m_s2:
            return GateDecision(
                False, {**scores, "flight_accel_m_s2": mean},
                f"infeasible: all feet leave the floor for {(end - start) / fps:.2f} s from {start / fps:.2f} s while "
                f"the body does not fall freely (vertical acceleration {mean:.1f} m/s², gravity is {-GRAVITY:.1f})",
            )  # fmt: skip
        height = float(root_z[start:end].max() - stand_height)
        if height > ceiling:
            return GateDecision(
                False, {**scores, "jump_m": height},
                f"infeasible: a jump {100 * height:.0f} cm high at {start / fps:.2f} s; this robot jumps at most "
                f"{100 * ceiling:.0f} cm",
            )  # fmt: skip
    return GateDecision(True, scores)
