"""The universal tracker's weights as the gate loads them (built in: ``config.UNIVERSAL_WEIGHTS``): the
actor's and critic's parameters (float16, observation normalisers included), the observation terms the actor
reads, its hidden layers, and the recipe that made them."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch
from rsl_rl.runners import OnPolicyRunner

from pipeline.tracking import config
from pipeline.tracking.config import PPOConfig, TrackingSettings, network_mismatch
from pipeline.tracking.env import TrackingEnv


@dataclass(frozen=True)
class UniversalWeights:
    actor: dict[str, torch.Tensor]
    critic: dict[str, torch.Tensor]
    observation: dict[str, int]  # term → size, in the order the actor reads them
    hidden_dims: tuple[int, ...]
    recipe: dict  # UniversalSettings as a dict, plus "trained": what training reached

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        torch.save(
            {"actor": self.actor, "critic": self.critic, "observation": self.observation,
             "hidden_dims": list(self.hidden_dims), "recipe": self.recipe},
            path,
        )  # fmt: skip
        return path

    @staticmethod
    def load(path: str | Path) -> UniversalWeights:
        saved = torch.load(path, map_location="cpu", weights_only=True)
        return UniversalWeights(
            saved["actor"], saved["critic"], dict(saved["observation"]), tuple(saved["hidden_dims"]), saved["recipe"]
        )

    def check_fits(self, env: TrackingEnv, ppo: PPOConfig) -> None:
        """A clear error where an env or networks differ from those the tracker was trained with."""
        if list(env.observation_sizes().items()) != list(self.observation.items()):
            raise ValueError(
                f"the universal tracker reads the observation terms {self.observation}; this env gives "
                f"{env.observation_sizes()} (EnvConfig.future_frames must be "
                f"{tuple(self.recipe['env']['future_frames'])})"
            )
        if (mismatch := network_mismatch(self.hidden_dims, self.recipe["ppo"]["experts"], ppo)) is not None:
            raise ValueError(mismatch)

    def load_into(self, runner: OnPolicyRunner) -> None:
        for module, state in ((runner.alg.actor, self.actor), (runner.alg.critic, self.critic)):
            own = module.state_dict()
            module.load_state_dict({k: v.to(own[k].dtype) for k, v in state.items()})


def starting_weights(settings: TrackingSettings) -> UniversalWeights | None:
    """Where a batch's policies start: the built-in universal tracker, or (None) from scratch."""
    return UniversalWeights.load(config.UNIVERSAL_WEIGHTS) if settings.starts_from == "universal" else None
