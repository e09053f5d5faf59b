"""Calibrating a semantic-gate embedder: similarity of correct re-renders against wrong trajectories.

Positives are the trajectory a clip shows; negatives are plausible mistakes an extraction could make
(another motion, the right motion time-shifted, the left and right legs swapped, a frozen pose). The
threshold is put where the two similarity distributions separate best.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def swapped_legs(states: np.ndarray) -> np.ndarray:
    """Left and right legs exchanged (FL↔FR, RL↔RR; hip abduction mirrored), the root unchanged."""
    out = states.copy()
    legs = states[:, 7:].reshape(len(states), 4, 3).copy()
    legs = legs[:, [1, 0, 3, 2]]
    legs[..., 0] *= -1
    out[:, 7:] = legs.reshape(len(states), 12)
    return out


def time_shifted(states: np.ndarray, frames: int) -> np.ndarray:
    """The trajectory ``frames`` later (held at the first state while it has not started)."""
    return np.concatenate([np.repeat(states[:1], frames, axis=0), states[:-frames]])[: len(states)]


def frozen(states: np.ndarray) -> np.ndarray:
    return np.repeat(states[:1], len(states), axis=0)


def other_motion(states: np.ndarray, other: np.ndarray) -> np.ndarray:
    """Another clip's trajectory, cut or held to this clip's length."""
    if len(other) >= len(states):
        return other[: len(states)].copy()
    return np.concatenate([other, np.repeat(other[-1:], len(states) - len(other), axis=0)])


def negatives(states: np.ndarray, other: np.ndarray, fps: float) -> dict[str, np.ndarray]:
    return {
        "other_motion": other_motion(states, other),
        "time_shifted": time_shifted(states, max(1, round(0.5 * fps))),
        "swapped_legs": swapped_legs(states),
        "frozen": frozen(states),
    }


def roc_auc(positives: np.ndarray, negatives_: np.ndarray) -> float:
    """Probability that a positive scores above a negative (ties count half)."""
    p, n = np.asarray(positives)[:, None], np.asarray(negatives_)[None, :]
    return float((p > n).mean() + 0.5 * (p == n).mean())


@dataclass(frozen=True)
class Calibration:
    threshold: float
    auc: float
    true_pass_rate: float  # positives at or above the threshold
    false_pass_rate: float  # negatives at or above it


def calibrate(positives: np.ndarray, negatives_: np.ndarray) -> Calibration:
    """The threshold maximising pass rate of positives minus pass rate of negatives (Youden's J);
    placed midway between the neighbouring scores so it does not sit on a measured point."""
    scores = np.unique(np.concatenate([positives, negatives_]))
    candidates = np.concatenate([[scores[0] - 1e-6], (scores[1:] + scores[:-1]) / 2, [scores[-1] + 1e-6]])
    tpr = (positives[None, :] >= candidates[:, None]).mean(1)
    fpr = (negatives_[None, :] >= candidates[:, None]).mean(1)
    best = int(np.argmax(tpr - fpr))
    return Calibration(float(candidates[best]), roc_auc(positives, negatives_), float(tpr[best]), float(fpr[best]))


def landmark_displacement(robot, camera, states: np.ndarray, truth: np.ndarray) -> float:
    """Mean pixel distance between the landmarks of two trajectories under ``camera``: how wrong a
    trajectory looks. A 'wrong' trajectory that moves the landmarks less than the extraction's own
    error is no mistake to catch (a symmetric bow with its legs swapped is the same bow)."""
    import torch

    from pipeline.robot.kinematics import ForwardKinematics

    fk = ForwardKinematics(robot, dtype=torch.float64)
    a = camera.project_np(fk.landmarks(torch.tensor(np.asarray(states))).numpy())
    b = camera.project_np(fk.landmarks(torch.tensor(np.asarray(truth))).numpy())
    return float(np.linalg.norm(a - b, axis=-1).mean())


def extraction_like(states: np.ndarray, rng: np.random.Generator, joint_deg: float, root_m: float) -> np.ndarray:
    """The trajectory with smooth errors of an extraction's size (joint angles, root position)."""
    from scipy.ndimage import gaussian_filter1d

    out = states.copy()
    out[:, 7:] += gaussian_filter1d(rng.normal(0, np.radians(joint_deg), size=out[:, 7:].shape), 3, axis=0)
    out[:, :3] += gaussian_filter1d(rng.normal(0, root_m, size=out[:, :3].shape), 3, axis=0)
    return out
