"""Evaluation: every motion from frame 0 to its end, deterministic policy, no noise, pushes or
randomisation. Success = no termination; errors averaged over the steps tracked."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import torch

from pipeline.tracking.env import TrackingEnv


@dataclass(frozen=True)
class Evaluation:
    success: bool
    steps: int  # policy steps survived (of the motion's length - 1)
    mpjpe_deg: float
    mbpe_mm: float
    mrpe_cm: float
    mroe_deg: float
    mean_reward: float  # per policy step while tracking

    @staticmethod
    def empty() -> Evaluation:
        return Evaluation(False, 0, math.nan, math.nan, math.nan, math.nan, math.nan)

    def metrics(self) -> dict[str, float]:
        return {
            "success": float(self.success),
            "steps": float(self.steps),
            "mpjpe_deg": self.mpjpe_deg,
            "mbpe_mm": self.mbpe_mm,
            "mrpe_cm": self.mrpe_cm,
            "mroe_deg": self.mroe_deg,
            "mean_reward": self.mean_reward,
        }


@torch.inference_mode()
def evaluate(env: TrackingEnv, policies: list[Callable]) -> list[Evaluation]:
    """``env`` in evaluation configuration; ``policies[m]`` acts for motion m's envs."""
    if env.cfg.randomise or env.cfg.noise:
        raise ValueError("evaluate on an env made with EnvConfig.evaluation()")
    env.reset_all()
    obs = env.get_observations()
    n = env.num_envs
    alive = torch.ones(n, dtype=torch.bool, device=env.device)
    running = torch.ones(n, dtype=torch.bool, device=env.device)
    sums = {k: torch.zeros(n, device=env.device) for k in ("joint", "body_pos", "root_pos", "root_ori", "reward")}
    steps = torch.zeros(n, device=env.device)
    for _ in range(env.max_episode_length - 1):
        actions = torch.cat([policy(obs[sl]) for policy, sl in zip(policies, env.slices, strict=True)])
        obs, reward, _, _ = env.step(actions)
        for k in sums:
            sums[k] += torch.where(running, reward if k == "reward" else env.last_metrics[k], 0.0)
        steps += running.float()
        alive &= ~(running & env.last_terminated)
        running &= ~(env.last_terminated | env.last_time_out)
        if not running.any():
            break
    out = []
    for sl in env.slices:
        count = steps[sl].sum().clamp_min(1)
        mean = {k: float(v[sl].sum() / count) for k, v in sums.items()}
        out.append(
            Evaluation(
                success=bool(alive[sl].all()),
                steps=int(steps[sl].min()),
                mpjpe_deg=math.degrees(mean["joint"]),
                mbpe_mm=1000 * mean["body_pos"],
                mrpe_cm=100 * mean["root_pos"],
                mroe_deg=math.degrees(mean["root_ori"]),
                mean_reward=mean["reward"],
            )
        )
    return out
