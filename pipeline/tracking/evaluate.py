"""Evaluation: every env of a motion plays one episode of the whole motion from frame 0 with the policy's
mean action; per episode its mean errors, their worst second, their worst frames, and whether it ended by a
termination. The env's configuration says what is random (``EnvConfig.evaluation`` for the gate,
``deterministic``).

The worst second (the largest mean over any ``WINDOW_S`` of the episode) is there because a clip's action
may be a small part of it: a jump between seconds of standing is missed by whole-clip means, standing still
through it scores like tracking it; in its worst second it does not."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import torch

from pipeline.tracking.criteria import WORST_SECOND
from pipeline.tracking.env import TrackingEnv

# Per-step metric of the env → (mean error, worst frame) in report units.
DEGREES = math.degrees(1.0)
_UNITS = {"joint": DEGREES, "body_pos": 1000.0, "foot_pos": 1000.0, "root_pos": 100.0, "root_ori": DEGREES}
_NAMES = {
    "joint": "mpjpe_deg",
    "body_pos": "mbpe_mm",
    "foot_pos": "mfpe_mm",
    "root_pos": "mrpe_cm",
    "root_ori": "mroe_deg",
}
_PEAKS = {"joint": "peak_joint_deg", "root_pos": "peak_root_cm", "root_ori": "peak_ori_deg"}
WINDOW_S = 1.0


@dataclass(frozen=True)
class Evaluation:
    # Per episode: completed (1/0), steps, mpjpe_deg ..., worst_second_mpjpe_deg ... and peak_* .
    episodes: tuple[dict[str, float], ...]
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
    def mfpe_mm(self) -> float:
        return self.mean("mfpe_mm")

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
    history: dict[str, list[torch.Tensor]] = {k: [] for k in _UNITS}  # per step, 0 once an episode has ended
    for _ in range(env.max_episode_length - 1):
        actions = torch.cat([policy(obs[sl]) for policy, sl in zip(policies, env.slices, strict=True)])
        obs, reward, _, _ = env.step(actions)
        for k in sums:
            sums[k] += torch.where(running, reward if k == "reward" else env.last_metrics[k], 0.0)
        for k in history:
            history[k].append(torch.where(running, env.last_metrics[k], 0.0))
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
    window = max(1, round(WINDOW_S / env.dt))
    rows |= {
        WORST_SECOND[_NAMES[k]]: _worst_window(torch.stack(h), steps, window) * _UNITS[k] for k, h in history.items()
    }
    rows |= {name: peaks[k] * _UNITS[k] for k, name in _PEAKS.items()}
    table = {k: v.cpu().tolist() for k, v in rows.items()}
    reward = (sums["reward"] / count).cpu()
    out = []
    for sl in env.slices:
        episodes = tuple({k: float(v[i]) for k, v in table.items()} for i in range(sl.start, sl.stop))
        out.append(Evaluation(episodes, float(reward[sl].mean())))
    return out


def _worst_window(values: torch.Tensor, steps: torch.Tensor, window: int) -> torch.Tensor:
    """Per env (column), the largest mean of ``window`` consecutive steps among its first ``steps``; an episode
    shorter than the window gets its mean."""
    total = torch.cat([torch.zeros_like(values[:1]), values.cumsum(0)])  # total[t]: sum of the first t steps
    whole = total[steps.long(), torch.arange(values.shape[1], device=values.device)] / steps.clamp_min(1)
    if len(values) < window:
        return whole
    means = (total[window:] - total[:-window]) / window  # row i: steps i .. i + window - 1
    ends = torch.arange(window, len(values) + 1, device=values.device)[:, None]
    within = torch.where(ends <= steps, means, 0.0).amax(0)
    return torch.where(steps >= window, within, whole)
