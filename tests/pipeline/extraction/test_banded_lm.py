"""The fit's solver: block-banded normal equations solved exactly, and the tangent space it steps in."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pipeline.extraction.banded_lm import TANGENT, Problem, _Banded, minimise, normal_equations, retract, tangent_map
from pipeline.robot.sampling import random_states


@pytest.mark.parametrize("frames", [1, 2, 5, 8])
def test_the_banded_step_is_the_dense_solution_with_frame_0_held(frames):
    rng = np.random.default_rng(frames)
    n = frames * TANGENT
    # A random system with exactly the band: residuals over frames t, t+1, t+2.
    eq = _Banded(frames, torch.zeros(1, dtype=torch.float64))
    for start in range(frames):
        reach = min(3, frames - start)
        jac = [torch.as_tensor(rng.normal(size=(1, 40, TANGENT))) for _ in range(reach)]
        eq.add(start, jac, torch.as_tensor(rng.normal(size=(1, 40))))
    dense = np.zeros((n, n))
    for k, blocks in enumerate(eq.blocks):
        for t, block in enumerate(blocks.numpy()):
            i, j = t * TANGENT, (t + k) * TANGENT
            dense[i : i + TANGENT, j : j + TANGENT] = block
            dense[j : j + TANGENT, i : i + TANGENT] = block.T
    damping = 0.1
    held = slice(TANGENT, n)
    system = dense[held, held] + damping * np.diag(np.diag(dense[held, held]))
    expected = np.linalg.solve(system, -eq.gradient.numpy().reshape(-1)[held])
    step = eq.solve(damping).numpy().reshape(-1)
    np.testing.assert_allclose(step[:TANGENT], 0.0)
    np.testing.assert_allclose(step[TANGENT:], expected, rtol=1e-5, atol=1e-8)


def test_the_tangent_map_is_the_derivative_of_a_step(go2):
    states = torch.as_tensor(random_states(go2, 4, seed=2))
    h = 1e-6
    steps = torch.eye(TANGENT, dtype=torch.float64)
    numeric = torch.stack([(retract(states, h * e.expand(4, -1)) - states) / h for e in steps], -1)
    torch.testing.assert_close(tangent_map(states), numeric, atol=1e-5, rtol=0)


def test_a_smooth_path_through_noisy_targets_is_found_in_few_steps():
    """Per-frame pull towards targets, a pair term on one coordinate and the acceleration penalty: a linear
    least-squares problem, whose minimum (zero gradient but at the held frame 0) takes a few steps."""
    frames = 30
    rng = np.random.default_rng(0)
    start = torch.zeros(frames, 19, dtype=torch.float64)
    start[:, 3] = 1.0  # identity quaternions
    targets = torch.as_tensor(rng.normal(size=(frames, 12)))

    def frame(states):
        return states[..., 7:] - targets, states[..., :1]

    pair_weight = torch.full((frames - 1, 1), 0.5, dtype=torch.float64)

    def cost(states):
        accel = states[2:] - 2 * states[1:-1] + states[:-2]
        r, p = frame(states)
        return 0.5 * (r**2).sum() + 0.5 * ((pair_weight * (p[1:] - p[:-1])) ** 2).sum() + (accel**2).sum()

    problem = Problem(frame, lambda r: torch.ones_like(r), pair_weight, 2.0, cost)
    solved = minimise(problem, start, iterations=20, tolerance=1e-12)
    assert normal_equations(problem, solved).gradient[1:].abs().max() < 1e-6  # frame 0 is held
    assert float(cost(minimise(problem, start, iterations=3, tolerance=1e-12))) == pytest.approx(float(cost(solved)))
