"""The choreographer: a behaviour program becomes a smooth, foot-anchored, IK-solved Motion.

``shapes`` (smooth phase functions) → ``signals`` (what a behaviour asks of the body) → ``primitives`` (one
per vocabulary behaviour) → ``solver`` (layout in time, feet placed and legs solved).
"""

from pipeline.generation.choreography.solver import (
    MAX_CLIP_S,
    MIN_CLIP_S,
    Choreographer,
    Choreography,
    ChoreographyError,
    plan,
)

__all__ = ["MAX_CLIP_S", "MIN_CLIP_S", "Choreographer", "Choreography", "ChoreographyError", "plan"]
