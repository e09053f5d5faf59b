"""Smooth scalar shapes over a behaviour's phase u ∈ [0, 1]: the building blocks of every primitive."""

from __future__ import annotations

import numpy as np


def smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (x * (6 * x - 15) + 10)


def envelope(u: np.ndarray, ramp: float = 0.2) -> np.ndarray:
    """0 → 1 → 0 with zero slope at both ends."""
    return smoothstep(u / ramp) * smoothstep((1 - u) / ramp)


def window(u: np.ndarray, start: float, end: float, ramp: float = 0.1) -> np.ndarray:
    """≈1 inside [start, end], smooth 0 outside."""
    return smoothstep((u - start) / ramp) * smoothstep((end - u) / ramp)


def pulses(u: np.ndarray, count: int, start: float = 0.1, end: float = 0.9, width: float = 0.7) -> np.ndarray:
    """`count` smooth bumps spread over [start, end]; each occupies `width` of its slot."""
    v = (u - start) / (end - start) * count
    slot = np.floor(v)
    frac = v - slot
    bump = np.sin(np.pi * np.clip(frac / width, 0, 1)) ** 2
    return np.where((v >= 0) & (v < count), bump, 0.0)


def osc(u: np.ndarray, cycles: float) -> np.ndarray:
    return np.sin(2 * np.pi * cycles * u)
