"""Motions: the 19-D state trajectory type, resampling, velocities, body kinematics, formats, features."""

from pipeline.motion.motion import STATE_DIM, Motion, MotionError

__all__ = ["STATE_DIM", "Motion", "MotionError"]
