"""The Motion type: a robot state trajectory at a fixed frame rate.

A state is 19 floats: root position xyz (m, world, z up), root orientation quaternion **w x y z**,
12 joint angles (rad) in the robot description's order (FL, FR, RL, RR × hip, thigh, calf).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

STATE_DIM = 19
QUAT_TOLERANCE = 1e-3


class MotionError(ValueError):
    """A motion's data is malformed: wrong shape, non-finite, bad quaternion or out of limits."""


@dataclass(frozen=True)
class Motion:
    states: np.ndarray  # (T, 19) float64
    fps: float
    name: str = ""
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        states = np.array(self.states, dtype=np.float64)  # own copy: freezing it must not freeze the caller's
        if states.ndim != 2 or states.shape[1] != STATE_DIM:
            raise MotionError(f"motion {self.name!r}: states must be (T, {STATE_DIM}), got {states.shape}")
        if len(states) < 1:
            raise MotionError(f"motion {self.name!r}: no frames")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise MotionError(f"motion {self.name!r}: fps must be positive, got {self.fps}")
        bad = ~np.isfinite(states).all(axis=1)
        if bad.any():
            raise MotionError(f"motion {self.name!r}: non-finite values in frame {int(np.argmax(bad))}")
        norms = np.linalg.norm(states[:, 3:7], axis=1)
        off = np.abs(norms - 1.0) > QUAT_TOLERANCE
        if off.any():
            t = int(np.argmax(off))
            raise MotionError(
                f"motion {self.name!r}: root quaternion of frame {t} has norm {norms[t]:.4f}, expected unit w x y z"
            )
        states.setflags(write=False)
        object.__setattr__(self, "states", states)

    @staticmethod
    def from_parts(
        root_pos: np.ndarray,
        root_quat_wxyz: np.ndarray,
        joint_pos: np.ndarray,
        fps: float,
        name: str = "",
        meta: dict[str, Any] | None = None,
    ) -> Motion:
        """Assemble a motion; the quaternions are normalised (importers hand over rounded data)."""
        quat = np.asarray(root_quat_wxyz, dtype=np.float64)
        norms = np.linalg.norm(quat, axis=-1, keepdims=True)
        if (norms < 0.5).any() or (norms > 1.5).any():
            t = int(np.argmax((norms[:, 0] < 0.5) | (norms[:, 0] > 1.5)))
            raise MotionError(f"motion {name!r}: frame {t} has no valid root quaternion (norm {norms[t, 0]:.3f})")
        states = np.concatenate(
            [np.asarray(root_pos, dtype=np.float64), quat / norms, np.asarray(joint_pos, dtype=np.float64)], axis=1
        )
        return Motion(states, float(fps), name, dict(meta or {}))

    # --- views -----------------------------------------------------------------------------------
    @property
    def num_frames(self) -> int:
        return len(self.states)

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return (self.num_frames - 1) / self.fps

    @property
    def root_pos(self) -> np.ndarray:
        return self.states[:, 0:3]

    @property
    def root_quat(self) -> np.ndarray:
        return self.states[:, 3:7]

    @property
    def joint_pos(self) -> np.ndarray:
        return self.states[:, 7:]

    def with_states(self, states: np.ndarray, fps: float | None = None) -> Motion:
        return replace(self, states=states, fps=self.fps if fps is None else fps)

    def with_meta(self, **values: Any) -> Motion:
        """A copy with metadata added (None values are left out)."""
        return replace(self, meta={**self.meta, **{k: v for k, v in values.items() if v is not None}})

    # --- checks ----------------------------------------------------------------------------------
    def check_joint_limits(self, limits: np.ndarray, tolerance: float = 0.05) -> None:
        """Raise MotionError naming the first joint and frame outside [lo - tol, hi + tol] (rad)."""
        limits = np.asarray(limits)
        below = self.joint_pos < limits[:, 0] - tolerance
        above = self.joint_pos > limits[:, 1] + tolerance
        bad = below | above
        if bad.any():
            t, j = np.argwhere(bad)[0]
            raise MotionError(
                f"motion {self.name!r}: joint {j} = {self.joint_pos[t, j]:.3f} rad at frame {t} is outside "
                f"[{limits[j, 0]:.3f}, {limits[j, 1]:.3f}] (tolerance {tolerance})"
            )
