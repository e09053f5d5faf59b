"""A clip led in from a standing pose: what a video of it starts with, since extraction anchors frame 0 to the
robot's standing pose."""

from __future__ import annotations

import numpy as np

from pipeline import rotations as rot
from pipeline.motion.motion import Motion


def with_lead_in(clip: Motion, stand: np.ndarray, seconds: float = 0.5) -> tuple[Motion, int]:
    """``stand`` (a 19-D state) eased into the clip's first frame over ``seconds``, then the clip, moved so that
    it starts at the origin; and the number of lead-in frames."""
    states = clip.states.copy()
    states[:, :2] -= states[0, :2]
    n = int(seconds * clip.fps)
    w = (1 - np.cos(np.linspace(0, np.pi, n))) / 2
    lead = stand + w[:, None] * (states[0] - stand)
    lead[:, 3:7] = rot.np_apply(rot.slerp, np.tile(stand[3:7], (n, 1)), np.tile(states[0, 3:7], (n, 1)), w)
    return Motion(np.concatenate([lead, states]), clip.fps, name=clip.name), n
