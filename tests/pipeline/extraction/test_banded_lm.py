"""The fit's solver: block-banded normal equations solved exactly, and the tangent space it steps in."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pipeline.extraction.banded_lm import TANGENT, Problem, _Banded, minimise, normal_equations, retract, tangent_map
from pipeline.robot.sampling import random_states


def _random_band(frames: int, seed: int) -> _Banded:
    """A random system with exactly the band: residuals over frames t, t+1, t+2."""
    rng = np.random.default_rng(seed)
    eq = _Banded(1, frames, torch.zeros(1, dtype=torch.float64))
    for start in range(frames):
        reach = min(3, frames - start)
        jac = [torch.as_tensor(rng.normal(size=(1, 1, 40, TANGENT))) for _ in range(reach)]
        eq.add(start, jac, torch.as_tensor(rng.normal(size=(1, 1, 40))))
    return eq


def _dense_step(eq: _Banded, free: int, damping: float) -> np.ndarray:
    """The damped Gauss–Newton step with frames 1..free-1 moving, solved densely."""
    n = len(eq.gradient[0]) * TANGENT
    dense = np.zeros((n, n))
    for k, blocks in enumerate(eq.blocks):
        for t, block in enumerate(blocks[0].numpy()):
            i, j = t * TANGENT, (t + k) * TANGENT
            dense[i : i + TANGENT, j : j + TANGENT] = block
            dense[j : j + TANGENT, i : i + TANGENT] = block.T
    moving = slice(TANGENT, free * TANGENT)
    system = dense[moving, moving] + damping * np.diag(np.diag(dense[moving, moving]))
    return np.linalg.solve(system, -eq.gradient[0].numpy().reshape(-1)[moving])


@pytest.mark.parametrize("frames", [1, 2, 5, 8, 37, 75])  # 75: 38 pairs, six levels of reduction
def test_the_banded_step_is_the_dense_solution_with_frame_0_held(frames):
    eq = _random_band(frames, seed=frames)
    free = torch.arange(frames)[None] > 0
    step = eq.solve(torch.tensor([0.1], dtype=torch.float64), free).numpy().reshape(-1)
    np.testing.assert_allclose(step[:TANGENT], 0.0)
    np.testing.assert_allclose(step[TANGENT:], _dense_step(eq, frames, 0.1), rtol=1e-5, atol=1e-8)


def test_packed_systems_are_solved_each_as_its_own_with_their_padding_held():
    """Two clips of 7 and 4 frames packed (the second padded to 7), each with its own damping: each step is the
    clip's own dense solution, and the padding does not move."""
    long, short = _random_band(7, seed=1), _random_band(4, seed=2)
    packed = _Banded(2, 7, torch.zeros(1, dtype=torch.float64))
    for k in range(3):
        packed.blocks[k][0] = long.blocks[k][0]
        packed.blocks[k][1, : 4 - k] = short.blocks[k][0]
    packed.gradient[0], packed.gradient[1, :4] = long.gradient[0], short.gradient[0]
    free = torch.tensor([[False] + [True] * 6, [False] + [True] * 3 + [False] * 3])
    step = packed.solve(torch.tensor([0.1, 2.0], dtype=torch.float64), free).numpy()
    np.testing.assert_allclose(step[0, 1:].reshape(-1), _dense_step(long, 7, 0.1), rtol=1e-5, atol=1e-8)
    np.testing.assert_allclose(step[1, 1:4].reshape(-1), _dense_step(short, 4, 2.0), rtol=1e-5, atol=1e-8)
    np.testing.assert_allclose(step[1, 4:], 0.0)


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
    start = torch.zeros(1, frames, 19, dtype=torch.float64)
    start[..., 3] = 1.0  # identity quaternions
    targets = torch.as_tensor(rng.normal(size=(1, frames, 12)))

    def frame(states):
        return states[..., 7:] - targets, states[..., :1]

    pair_weight = torch.full((1, frames - 1, 1), 0.5, dtype=torch.float64)
    free = torch.arange(frames)[None] > 0

    def cost(states):
        accel = states[:, 2:] - 2 * states[:, 1:-1] + states[:, :-2]
        r, p = frame(states)
        pairs = (pair_weight * (p[:, 1:] - p[:, :-1])) ** 2
        return 0.5 * (r**2).sum((1, 2)) + 0.5 * pairs.sum((1, 2)) + (accel**2).sum((1, 2))

    accel_weight = torch.full((1, frames - 2), 2.0, dtype=torch.float64)
    problem = Problem(frame, lambda r: torch.ones_like(r), pair_weight, accel_weight, cost, free)
    solved = minimise(problem, start, iterations=20, tolerance=1e-12)
    assert normal_equations(problem, solved).gradient[0, 1:].abs().max() < 1e-6  # frame 0 is held
    assert float(cost(minimise(problem, start, iterations=3, tolerance=1e-12))) == pytest.approx(float(cost(solved)))
