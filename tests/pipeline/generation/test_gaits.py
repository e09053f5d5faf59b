import numpy as np
import pytest
import torch

from pipeline.generation.gaits import PATTERNS, gait_sequence
from pipeline.robot.kinematics import ForwardKinematics


@pytest.mark.parametrize("pattern", sorted(PATTERNS))
def test_a_gait_moves_its_legs_in_its_pattern_within_the_joint_limits_and_stands_on_the_floor(go2, pattern):
    rng = np.random.default_rng(3)
    states = gait_sequence(go2, rng, pattern=pattern)
    lo, hi = go2.joint_limits.T
    assert states.shape == (100, 19) and np.isfinite(states).all()
    assert ((states[:, 7:] >= lo - 1e-9) & (states[:, 7:] <= hi + 1e-9)).all()
    np.testing.assert_allclose(np.linalg.norm(states[:, 3:7], axis=1), 1.0, atol=1e-9)
    lowest = ForwardKinematics(go2, dtype=torch.float64).landmarks(torch.tensor(states)).numpy()[..., 2].min(1)
    np.testing.assert_allclose(lowest, 0.02, atol=1e-6)
    thighs = states[:, 8::3]  # FL, FR, RL, RR
    assert thighs.std(0).min() > 0.05, "every leg swings"
    corr = np.corrcoef(thighs.T)
    for a in range(4):
        for b in range(a + 1, 4):
            offset = abs(PATTERNS[pattern][a] - PATTERNS[pattern][b]) % 1.0
            if offset == 0.0:
                assert corr[a, b] > 0.8, (a, b, corr[a, b])
            elif offset == 0.5:
                assert corr[a, b] < -0.5, (a, b, corr[a, b])


def test_random_gaits_swing_the_thighs_fast_and_wide(go2):
    rng = np.random.default_rng(0)
    states = np.concatenate([gait_sequence(go2, rng) for _ in range(12)])
    speed = np.abs(np.diff(states[:, 7:], axis=0)).max() * 50
    spread = np.ptp(states[:, 8::3], axis=0).min()
    assert speed > 5.0 and spread > 0.8, (speed, spread)
