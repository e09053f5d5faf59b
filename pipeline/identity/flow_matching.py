"""Flow matching on Wan2.2's shifted schedule, restricted to the low-noise expert's share of it.

Training sigmas follow the 1,000-step schedule s_i = (1000 − i)/1000 shifted by σ = k·s / (1 + (k − 1)·s)
(k = 5). Index 0 is pure noise; the low-noise expert (``transformer_2``) is trained on indices
[358, 1000), i.e. σ ≤ 0.90 — exactly Wan2.2-I2V-A14B's boundary ratio of 0.9, where inference hands
over from the high-noise expert. The model predicts the velocity v = ε − x0 of x_t = (1 − σ)·x0 + σ·ε,
so its clean-sample estimate is x̂0 = x_t − σ·v̂.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class FlowSchedule:
    shift: float = 5.0
    num_train_timesteps: int = 1000
    first_index: int = 358  # the paper's [0.358, 1.0] of the schedule

    def sigmas(self) -> torch.Tensor:
        """(num_train_timesteps,) σ by index, descending from 1."""
        n = self.num_train_timesteps
        s = (n - torch.arange(n, dtype=torch.float64)) / n
        return (self.shift * s / (1 + (self.shift - 1) * s)).float()

    def sample(self, batch: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """(batch,) σ drawn uniformly over the indices [first_index, num_train_timesteps)."""
        index = torch.randint(self.first_index, self.num_train_timesteps, (batch,), generator=generator)
        return self.sigmas()[index]


def _expand(sigma: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    return sigma.to(like).view(-1, *([1] * (like.dim() - 1)))


def noisy(x0: torch.Tensor, noise: torch.Tensor, sigma: torch.Tensor) -> torch.Tensor:
    s = _expand(sigma, x0)
    return (1 - s) * x0 + s * noise


def velocity_target(x0: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
    return noise - x0


def clean_estimate(x_t: torch.Tensor, velocity: torch.Tensor, sigma: torch.Tensor) -> torch.Tensor:
    return x_t - _expand(sigma, x_t) * velocity


def model_timestep(sigma: torch.Tensor) -> torch.Tensor:
    """The transformer's timestep input: σ on the 0–1000 scale, as the inference schedulers pass it."""
    return sigma * 1000.0
