"""Measure the robot's own limits for the tracking gate (the values in its description), in plain MuJoCo:

- collapse: the robot standing, its motors off: how far the anchor drops (a collapsed robot);
- tilt: rolled or pitched by an angle and held by its PD about the default pose (within the motors'
  torque-speed envelope): the largest tilt it comes back from;
- jump: how high a push of every leg at full torque from a crouch throws the root above its standing
  height, within the motors' torque-speed envelope.

    .venv/bin/python bench/terminations.py [--robot go2] [--model ../shared/assets/unitree_go2/scene.xml]
"""

from __future__ import annotations

import argparse
import math

import mujoco
import numpy as np

import pipeline  # noqa: F401  (GL backend before mujoco)
from pipeline import rotations as rot
from pipeline.robot.model import Robot, load_robot
from pipeline.robot.motors import torque_bounds
from pipeline.tracking.sim import pd_model

DT = 0.005
GRAVITY = 9.81


class Plant:
    """One robot in plain MuJoCo with PD about targets computed here, clipped to the motors' envelope."""

    def __init__(self, robot: Robot, kp_scale: float = 1.0):
        self.robot = robot
        self.model = pd_model(robot, DT)
        self.model.actuator_gainprm[:, 0] = 1.0  # torques come from step(): plain motors
        self.model.actuator_biasprm[:, :3] = 0.0
        self.model.actuator_forcelimited[:] = 0
        self.data = mujoco.MjData(self.model)
        d = robot.description
        m = self.model
        actuator_joint = [m.joint(int(m.actuator_trnid[a, 0])).name for a in range(m.nu)]
        self.column = np.array([actuator_joint.index(j) for j in d.joints])
        self.kp, self.kd = np.array(d.kp) * kp_scale, np.array(d.kd)
        self.torque_max = np.abs(pd_model(robot, DT).actuator_forcerange[self.column, 1])
        self.speed_limit = np.array(d.motors.velocity_limits)

    def reset(self, state: np.ndarray) -> None:
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = self.robot.state_to_qpos(state)
        mujoco.mj_forward(self.model, self.data)

    def state(self) -> np.ndarray:
        return self.robot.qpos_to_state(self.data.qpos)

    def step(self, target: np.ndarray | None, seconds: float) -> None:
        for _ in range(round(seconds / DT)):
            q = self.data.qpos[self.robot.joint_qpos_adr]
            qd = self.data.qvel[self.robot.joint_dof_adr]
            torque = np.zeros(12) if target is None else self.kp * (target - q) - self.kd * qd
            lo, hi = torque_bounds(self.torque_max, qd, self.speed_limit, self.robot.description.motors)
            self.data.ctrl[self.column] = np.clip(torque, lo, hi)
            mujoco.mj_step(self.model, self.data)


def collapse_drop(plant: Plant) -> float:
    stand = plant.robot.default_state()
    plant.reset(stand)
    plant.step(None, 2.0)
    return float(stand[2] - plant.state()[2])


def recovers(plant: Plant, axis: int, degrees: float) -> bool:
    state = plant.robot.default_state()
    vec = np.zeros(3)
    vec[axis] = math.radians(degrees)
    state[3:7] = rot.np_apply(rot.from_axis_angle, vec / max(np.linalg.norm(vec), 1e-9), np.linalg.norm(vec))
    plant.reset(state)
    lowest = min(float(plant.data.geom_xpos[g, 2]) for g in range(plant.model.ngeom) if plant.model.geom_bodyid[g])
    state[2] -= lowest - 0.03  # the lowest geom's centre just above the floor
    plant.reset(state)
    plant.step(plant.robot.default_state()[7:], 3.0)
    up = rot.np_apply(rot.rotate_inverse, plant.state()[3:7], np.array([0.0, 0.0, -1.0]))
    return bool(up[2] < -0.95)


def largest_recovered_tilt(plant: Plant, axis: int) -> float:
    last = 0.0
    for degrees in range(5, 91, 5):
        if not recovers(plant, axis, degrees):
            break
        last = float(degrees)
    return last


def simulated_jump(plant: Plant) -> float:
    crouch = plant.robot.default_state()
    crouch[7:] = np.tile([0.0, 1.3, -2.6], 4)
    plant.reset(crouch)
    plant.step(crouch[7:], 1.0)  # settle in the crouch
    start = plant.state()[2]
    top = start
    for _ in range(100):
        plant.step(np.tile([0.0, 0.6, -1.1], 4), 0.01)
        top = max(top, plant.state()[2])
    return float(top - plant.robot.default_state()[2])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robot", default="go2")
    parser.add_argument("--model", default=None)
    args = parser.parse_args()
    robot = load_robot(args.robot, model_path=args.model)
    plant = Plant(robot)
    drop = collapse_drop(plant)
    roll, pitch = largest_recovered_tilt(plant, 0), largest_recovered_tilt(plant, 1)
    reached = simulated_jump(Plant(robot, kp_scale=5.0))  # gains that saturate every motor
    tilt = min(roll, pitch) + 5.0  # the first angle it does not come back from
    print(f"robot {robot.description.name} ({args.model or 'built-in model'})")
    print(f"collapse: anchor drops {100 * drop:.1f} cm with the motors off")
    print(f"tilt: recovers from {roll:.0f}° of roll and {pitch:.0f}° of pitch; projected-gravity gap at "
          f"{tilt:.0f}°: {1 - math.cos(math.radians(tilt)):.2f}")  # fmt: skip
    print(f"jump: a full-torque push from a crouch lifts the root {100 * reached:.0f} cm above standing")


if __name__ == "__main__":
    main()
