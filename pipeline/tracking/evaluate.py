"""Evaluation: every env of a motion plays one episode of the whole motion from frame 0 with the policy's
mean action; per episode its mean errors and their worst frames, and whether it ended by a termination.
The env's configuration says what is random (``EnvConfig.evaluation`` for the gate, ``deterministic``)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import torch

from pipeline.tracking.env import TrackingEnv

# Per-step metric of the env → (mean error, worst frame) in report units.
_UNITS = {"joint": math.degrees(1.0), "body_pos": 1000.0, "root_pos": 100.0, "root_ori": math.degrees(1.0)}
_NAMES = {"joint": "mpjpe_deg", "body_pos": "mbpe_mm", "root_pos": "mrpe_cm", "root_ori": "mroe_deg"}
_PEAKS = {"joint": "peak_joint_deg", "root_pos": "peak_root_cm", "root_ori": "peak_ori_deg"}


@dataclass(frozen=True)
class Evaluation:
    episodes: tuple[dict[str, float], ...]  # completed (1/0), steps, mpjpe_deg ... and peak_* per episode
    mean_reward: float  # per policy step while tracking, over episodes

    @staticmethod
    def empty() -> Evaluation:
        return Evaluation((), math.nan)

    def mean(self, name: str) -> float:
        return sum(e[name] for e in self.episodes) / len(self.episodes) if self.episodes else math.nan

    @property
    def completed_share(self) -> float:
        return self.mean("completed")

    @property
    def mpjpe_deg(self) -> float:
        return self.mean("mpjpe_deg")

    @property
    def mbpe_mm(self) -> float:
        return self.mean("mbpe_mm")

    @property
    def mrpe_cm(self) -> float:
        return self.mean("mrpe_cm")

    @property
    def mroe_deg(self) -> float:
        return self.mean("mroe_deg")

    def summary(self) -> dict[str, float]:
        """Means over episodes of every per-episode figure."""
        names = self.episodes[0].keys() if self.episodes else ()
        return {**{n: self.mean(n) for n in names}, "mean_reward": self.mean_reward}


@torch.inference_mode()
def evaluate(env: TrackingEnv, policies: list[Callable]) -> list[Evaluation]:
    """``policies[m]`` acts for motion m's envs (one episode per env)."""
    if env.cfg.randomise:
        raise ValueError("evaluate on an env made with EnvConfig.evaluation() or .deterministic()")
    env.reset_all()
    obs = env.get_observations()
    n = env.num_envs
    completed = torch.ones(n, dtype=torch.bool, device=env.device)
    running = torch.ones(n, dtype=torch.bool, device=env.device)
    sums = {k: torch.zeros(n, device=env.device) for k in (*_UNITS, "reward")}
    peaks = {k: torch.zeros(n, device=env.device) for k in _PEAKS}
    steps = torch.zeros(n, device=env.device)
    for _ in range(env.max_episode_length - 1):
        actions = torch.cat([policy(obs[sl]) for policy, sl in zip(policies, env.slices, strict=True)])
        obs, reward, _, _ = env.step(actions)
        for k in sums:
            sums[k] += torch.where(running, reward if k == "reward" else env.last_metrics[k], 0.0)
        for k in peaks:
            peaks[k] = torch.where(running, torch.maximum(peaks[k], env.last_metrics[k]), peaks[k])
        steps += running.float()
        completed &= ~(running & env.last_terminated)
        running &= ~(env.last_terminated | env.last_time_out)
        if not running.any():
            break
    count = steps.clamp_min(1)
    rows = {"completed": completed.float(), "steps": steps}
    rows |= {_NAMES[k]: sums[k] / count * _UNITS[k] for k in _UNITS}
    rows |= {name: peaks[k] * _UNITS[k] for k, name in _PEAKS.items()}
    table = {k: v.cpu().tolist() for k, v in rows.items()}
    reward = (sums["reward"] / count).cpu()
    out = []
    for sl in env.slices:
        episodes = tuple({k: float(v[i]) for k, v in table.items()} for i in range(sl.start, sl.stop))
        out.append(Evaluation(episodes, float(reward[sl].mean())))
    return out
