"""What the recogniser reads and learns from: features that ignore where the robot starts, labels that follow
the choreographer's segments, augmentations that keep labels on their frames."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline import rotations as rot
from pipeline.alignment.corpus import (
    COUNTS,
    IGNORE,
    LABELS,
    LATERAL,
    STAND,
    Augmentation,
    augment,
    frame_labels,
)
from pipeline.alignment.features import FEATURE_FPS, FEATURES, trajectory_features
from pipeline.generation.choreography import Choreographer
from pipeline.motion.motion import Motion
from pipeline.prompts.proposal import parse_prompt


@pytest.fixture(scope="module")
def chor(go2):
    return Choreographer(go2)(parse_prompt("sit down, then wave your right paw twice"), seed=3)


def test_features_do_not_depend_on_where_the_robot_starts_or_faces(chor):
    motion = chor.motion
    turn = rot.np_apply(
        rot.from_axis_angle, np.tile([0.0, 0.0, 1.0], (motion.num_frames, 1)), np.full(motion.num_frames, 2.0)
    )
    states = motion.states.copy()
    c, s = np.cos(2.0), np.sin(2.0)
    states[:, :2] = states[:, :2] @ np.array([[c, s], [-s, c]]) + [3.0, -1.0]
    states[:, 3:7] = rot.np_apply(rot.multiply, turn, states[:, 3:7])
    moved = Motion(states, motion.fps)
    a, b = trajectory_features(motion), trajectory_features(moved)
    assert a.shape == (round(motion.duration * FEATURE_FPS) + 1, FEATURES)
    np.testing.assert_allclose(a, b, atol=1e-4)


def test_labels_follow_the_segments(chor):
    labels = frame_labels(chor)
    n = len(trajectory_features(chor.motion))
    assert len(labels.behaviour) == n
    assert labels.behaviour[0] == labels.behaviour[-1] == LABELS.index(STAND)  # standing at both ends
    sit, wave = (LABELS.index(name) for name in ("sit", "wave_paw"))
    seen = [b for i, b in enumerate(labels.behaviour) if i == 0 or b != labels.behaviour[i - 1]]
    assert seen == [LABELS.index(STAND), sit, wave, LABELS.index(STAND)]
    on_wave = labels.behaviour == wave
    assert (labels.lateral[on_wave] == LATERAL.index("right")).all()
    assert (labels.count[on_wave] == COUNTS.index(2)).all()
    assert (labels.count[labels.behaviour == sit] == IGNORE).all()  # sitting is not counted
    assert (labels.lateral[labels.behaviour == LABELS.index(STAND)] == IGNORE).all()


def test_augmented_clips_keep_their_labels_on_their_frames(chor):
    labels = frame_labels(chor)
    rng = np.random.default_rng(1)
    for _ in range(5):
        motion, moved = augment(chor.motion, labels, rng, Augmentation())
        assert len(moved.behaviour) == len(trajectory_features(motion))
        assert moved.behaviour[0] == moved.behaviour[-1] == LABELS.index(STAND)  # trimming leaves some standing
        assert not np.allclose(motion.states[:10, 7:], chor.motion.states[:10, 7:])  # noise was added
