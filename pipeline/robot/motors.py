"""The motors' torque-speed envelope: what torque a joint's motor can apply at its current speed.

Full torque (the actuator's range) in the direction of motion up to ``full_torque_speed_share`` of the speed
limit, then linearly less, none at the limit; against the motion (braking) always full. So a simulated
joint cannot be driven past its motor's speed. Works on numpy arrays and torch tensors alike.
"""

from __future__ import annotations

from typing import TypeVar

from pipeline.robot.description import MotorLimits

Array = TypeVar("Array")  # np.ndarray or torch.Tensor


def torque_bounds(torque_max: Array, joint_vel: Array, speed_limit: Array, motors: MotorLimits) -> tuple[Array, Array]:
    """(lowest, highest) torque per joint; ``torque_max`` and ``speed_limit`` broadcast against ``joint_vel``."""
    span = speed_limit * (1.0 - motors.full_torque_speed_share)
    forward = ((speed_limit - joint_vel) / span).clip(0.0, 1.0)  # share of +torque left while moving +
    backward = ((speed_limit + joint_vel) / span).clip(0.0, 1.0)  # share of -torque left while moving -
    return -torque_max * backward, torque_max * forward
