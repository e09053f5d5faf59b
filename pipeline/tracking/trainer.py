"""Training tracking policies: one PPO policy per motion, several motions sharing one simulator.

Each motion gets an rsl-rl-lib ``OnPolicyRunner`` (its PPO, models, TensorBoard logger, save and ONNX
export) built on a view of its slice of the shared env. ``OnPolicyRunner.learn`` steps an env of its
own, so the loop here is rsl-rl's (rollout → update → evaluate) driven in lockstep for all runners: one
simulator step serves every motion. A motion stops learning once its evaluation succeeds
``success_streak`` times in a row, or at the iteration budget.
"""

from __future__ import annotations

import contextlib
import io
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import torch
from rsl_rl.runners import OnPolicyRunner

from pipeline.motion import Motion
from pipeline.robot.model import Robot
from pipeline.tracking.config import EnvConfig, TrainConfig
from pipeline.tracking.env import TrackingEnv
from pipeline.tracking.evaluate import Evaluation, evaluate
from pipeline.tracking.export import export_policy


class MotionSlice:
    """The part of a shared env one motion's runner sees (what OnPolicyRunner reads of a VecEnv)."""

    def __init__(self, env: TrackingEnv, index: int):
        self.env, self.sl = env, env.slices[index]
        self.num_envs = self.sl.stop - self.sl.start
        self.num_actions = env.num_actions
        self.max_episode_length = int(env.ref.length[index])
        self.device = env.device
        self.cfg = env.cfg

    @property
    def episode_length_buf(self) -> torch.Tensor:
        return self.env.episode_length_buf[self.sl]

    def get_observations(self):
        return self.env.get_observations()[self.sl]

    def step(self, actions):
        raise RuntimeError("a motion slice is stepped by TrackingTrainer, with every other motion")


@dataclass
class TrackingResult:
    name: str
    success: bool
    iterations: int
    evaluation: Evaluation
    mean_reward: list[float] = field(default_factory=list)  # per iteration, per env step
    seconds: float = 0.0
    checkpoint: Path | None = None


class TrackingTrainer:
    def __init__(
        self,
        robot: Robot,
        motions: list[Motion],
        env_config: EnvConfig,
        train_config: TrainConfig,
        device: str = "cpu",
        log_dir: str | Path | None = None,
        seed: int = 0,
    ):
        torch.manual_seed(seed)
        self.robot, self.motions, self.train_config = robot, motions, train_config
        self.env = TrackingEnv(robot, motions, env_config, device, seed)
        eval_config = env_config.evaluation(train_config.eval_envs)
        self.eval_env = TrackingEnv(robot, motions, eval_config, device, seed + 1)
        self.log_dir = Path(log_dir) if log_dir else None
        self.runners = []
        for i, motion in enumerate(motions):
            run_dir = str(self.log_dir / _safe(motion.name or f"motion{i}")) if self.log_dir else None
            with contextlib.redirect_stdout(io.StringIO()):  # rsl-rl prints the models it builds
                runner = OnPolicyRunner(MotionSlice(self.env, i), train_config.ppo.runner_cfg(), run_dir, device)
            self.runners.append(runner)
        self.device = self.env.device

    def policies(self) -> list[Callable]:
        return [r.alg.get_policy() for r in self.runners]

    def train(self, progress: Callable[[int, int, list[TrackingResult]], None] | None = None) -> list[TrackingResult]:
        """rsl-rl's learn loop for every motion in lockstep: rollout → update → (every eval_interval) evaluate,
        until each motion has met its stopping rule or the budget is spent; then save and export."""
        cfg = self.train_config
        self.results = [TrackingResult(m.name, False, 0, Evaluation.empty()) for m in self.motions]
        self.active = [True] * len(self.motions)
        self._streak = [0] * len(self.motions)
        started = time.perf_counter()
        self._start_logging()

        def in_budget() -> bool:
            return cfg.time_budget_s is None or time.perf_counter() - started < cfg.time_budget_s

        obs = self.env.get_observations()
        it = 0
        while it < cfg.max_iterations and any(self.active) and in_budget():
            obs, reward_per_step, collect_s = self._rollout(obs)
            self._update(it, reward_per_step, collect_s)
            it += 1
            if it % cfg.eval_interval == 0 or it == cfg.max_iterations or not in_budget():
                self._evaluate()
            for r in self.results:
                r.seconds = time.perf_counter() - started
            if progress is not None:
                progress(it, cfg.max_iterations, self.results)
        self._finish()
        return self.results

    def _start_logging(self) -> None:
        for runner in self.runners:
            if runner.logger.log_dir is not None:
                with contextlib.redirect_stdout(io.StringIO()):
                    runner.logger.init_logging_writer()
            runner.alg.train_mode()

    def _rollout(self, obs):
        """``num_steps_per_env`` steps of the shared env: each active motion's policy acts and stores its
        transitions, a motion that has stopped learning acts deterministically. NaNs from the env are
        watched on the device and raised once per rollout (rsl-rl's check, without a sync per step)."""
        t0 = time.perf_counter()
        n = len(self.motions)
        reward_sum = torch.zeros(n, device=self.device)
        nan_seen = torch.zeros((), dtype=torch.bool, device=self.device)
        slices = self.env.slices
        steps = self.train_config.ppo.num_steps_per_env
        with torch.inference_mode():
            for _ in range(steps):
                actions = torch.cat(
                    [
                        r.alg.act(obs[sl]) if self.active[i] else r.alg.get_policy()(obs[sl])
                        for i, (r, sl) in enumerate(zip(self.runners, slices, strict=True))
                    ]
                )
                obs, rewards, dones, extras = self.env.step(actions)
                nan_seen |= rewards.isnan().any() | dones.isnan().any()
                for tensor in obs.values():
                    nan_seen |= tensor.isnan().any()
                for i, (runner, sl) in enumerate(zip(self.runners, slices, strict=True)):
                    reward_sum[i] += rewards[sl].mean()
                    if not self.active[i]:
                        continue
                    runner.alg.process_env_step(obs[sl], rewards[sl], dones[sl], {"time_outs": extras["time_outs"][sl]})
                    log = {k: v[sl].mean() for k, v in self.env.last_terms.items()}
                    runner.logger.process_env_step(rewards[sl], dones[sl], {"log": log}, None)
            if bool(nan_seen):
                raise ValueError("the tracking env returned NaN observations, rewards or dones in this rollout")
            for i, (runner, sl) in enumerate(zip(self.runners, slices, strict=True)):
                if self.active[i]:
                    runner.alg.compute_returns(obs[sl])
        return obs, (reward_sum / steps).tolist(), time.perf_counter() - t0

    def _update(self, it: int, reward_per_step: list[float], collect_s: float) -> None:
        """One PPO update per active motion, logged as rsl-rl logs it."""
        for i, runner in enumerate(self.runners):
            if not self.active[i]:
                continue
            t1 = time.perf_counter()
            losses = runner.alg.update()
            runner.current_learning_iteration = it
            self.results[i].iterations = it + 1
            self.results[i].mean_reward.append(reward_per_step[i])
            with contextlib.redirect_stdout(io.StringIO()):  # rsl-rl prints a report per iteration
                runner.logger.log(
                    it=it, start_it=0, total_it=self.train_config.max_iterations, collect_time=collect_s,
                    learn_time=time.perf_counter() - t1, loss_dict=losses, learning_rate=runner.alg.learning_rate,
                    action_std=runner.alg.get_policy().output_std, rnd_weight=None,
                )  # fmt: skip

    def _evaluate(self) -> None:
        """Evaluate every policy; a motion stops learning after ``success_streak`` successes in a row."""
        for i, ev in enumerate(evaluate(self.eval_env, self.policies())):
            if not self.active[i]:
                continue
            self.results[i].evaluation = ev
            self.results[i].success = ev.success
            self._streak[i] = self._streak[i] + 1 if ev.success else 0
            if self._streak[i] >= self.train_config.success_streak:
                self.active[i] = False
        for runner in self.runners:
            runner.alg.train_mode()

    def _finish(self) -> None:
        """Evaluate what never was (a budget under the interval), then save and export every policy."""
        if any(r.evaluation.steps == 0 for r in self.results):
            evaluations = evaluate(self.eval_env, self.policies())
            for result, ev in zip(self.results, evaluations, strict=True):
                if result.evaluation.steps == 0:
                    result.evaluation, result.success = ev, ev.success
        for result, runner in zip(self.results, self.runners, strict=True):
            if runner.logger.writer is not None:
                run_dir = Path(runner.logger.log_dir)
                runner.save(str(run_dir / "model.pt"))
                export_policy(runner, self.env, self.robot, run_dir)
                result.checkpoint = run_dir / "model.pt"
                runner.logger.stop_logging_writer()


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)[:80] or "motion"
