"""The low-noise expert's share of the shift-5 flow-matching schedule."""

from __future__ import annotations

import pytest
import torch

from pipeline.identity.flow_matching import FlowSchedule, clean_estimate, model_timestep, noisy, velocity_target


def test_the_low_noise_share_starts_at_wan22_i2v_boundary_of_0_9():
    sigmas = FlowSchedule().sigmas()
    assert len(sigmas) == 1000 and sigmas[0] == pytest.approx(1.0)
    assert torch.all(sigmas[1:] < sigmas[:-1])  # index 0 is pure noise, then descending
    assert sigmas[358] == pytest.approx(0.9, abs=1e-3)  # the A14B I2V boundary ratio
    assert sigmas[999] == pytest.approx(5 * 0.001 / (1 + 4 * 0.001))


def test_training_sigmas_come_only_from_indices_358_to_999():
    schedule = FlowSchedule()
    drawn = schedule.sample(20_000, torch.Generator().manual_seed(0))
    allowed = schedule.sigmas()[358:]
    assert drawn.max() <= allowed.max() + 1e-7 and drawn.min() >= allowed.min() - 1e-7
    assert drawn.max() > 0.85 and drawn.min() < 0.05  # the whole share is covered


def test_the_clean_estimate_is_exact_for_the_true_velocity():
    g = torch.Generator().manual_seed(1)
    x0, noise = torch.randn(3, 4, 2, 5, 5, generator=g), torch.randn(3, 4, 2, 5, 5, generator=g)
    sigma = torch.tensor([0.1, 0.5, 0.9])
    x_t = noisy(x0, noise, sigma)
    assert torch.allclose(x_t[1], 0.5 * x0[1] + 0.5 * noise[1])
    assert torch.allclose(clean_estimate(x_t, velocity_target(x0, noise), sigma), x0, atol=1e-6)
    assert torch.allclose(model_timestep(sigma), torch.tensor([100.0, 500.0, 900.0]))
