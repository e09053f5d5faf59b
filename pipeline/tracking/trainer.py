"""Training tracking policies: one PPO policy per motion, several motions sharing one simulator.

Each motion gets an rsl-rl-lib ``OnPolicyRunner`` (its PPO, models, TensorBoard logger, save and ONNX
export) built on a view of its slice of the shared env. ``OnPolicyRunner.learn`` steps an env of its
own, so the rollout here is driven in lockstep for all runners: one simulator step serves every
motion. A motion stops learning once its evaluation succeeds ``success_streak`` times in a row, or at
the iteration budget.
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
        eval_config = env_config.evaluation(len(motions) * train_config.eval_envs)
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
        cfg = self.train_config
        n = len(self.motions)
        results = [TrackingResult(m.name, False, 0, Evaluation.empty()) for m in self.motions]
        streak = [0] * n
        active = [True] * n
        started = time.perf_counter()
        for runner in self.runners:
            if runner.logger.log_dir is not None:
                with contextlib.redirect_stdout(io.StringIO()):
                    runner.logger.init_logging_writer()
            runner.alg.train_mode()
        obs = self.env.get_observations()
        it = 0

        def in_budget() -> bool:
            return cfg.time_budget_s is None or time.perf_counter() - started < cfg.time_budget_s

        while it < cfg.max_iterations and any(active) and in_budget():
            t0 = time.perf_counter()
            reward_sum = torch.zeros(n, device=self.device)
            with torch.inference_mode():
                for _ in range(cfg.ppo.num_steps_per_env):
                    actions = torch.cat(
                        [
                            r.alg.act(obs[sl]) if active[i] else r.alg.get_policy()(obs[sl])
                            for i, (r, sl) in enumerate(zip(self.runners, self.env.slices, strict=True))
                        ]
                    )
                    obs, rewards, dones, extras = self.env.step(actions)
                    for i, (runner, sl) in enumerate(zip(self.runners, self.env.slices, strict=True)):
                        reward_sum[i] += rewards[sl].mean()
                        if not active[i]:
                            continue
                        runner.alg.process_env_step(
                            obs[sl], rewards[sl], dones[sl], {"time_outs": extras["time_outs"][sl]}
                        )
                        log = {k: v[sl].mean() for k, v in self.env.last_terms.items()}
                        runner.logger.process_env_step(rewards[sl], dones[sl], {"log": log}, None)
                for i, (runner, sl) in enumerate(zip(self.runners, self.env.slices, strict=True)):
                    if active[i]:
                        runner.alg.compute_returns(obs[sl])
            collect = time.perf_counter() - t0
            for i, runner in enumerate(self.runners):
                if not active[i]:
                    continue
                t1 = time.perf_counter()
                losses = runner.alg.update()
                runner.current_learning_iteration = it
                results[i].iterations = it + 1
                results[i].mean_reward.append(float(reward_sum[i]) / cfg.ppo.num_steps_per_env)
                with contextlib.redirect_stdout(io.StringIO()):  # rsl-rl prints a report per iteration
                    runner.logger.log(
                        it=it, start_it=0, total_it=cfg.max_iterations, collect_time=collect,
                        learn_time=time.perf_counter() - t1, loss_dict=losses, learning_rate=runner.alg.learning_rate,
                        action_std=runner.alg.get_policy().output_std, rnd_weight=None,
                    )  # fmt: skip
            it += 1
            if it % cfg.eval_interval == 0 or it == cfg.max_iterations or not in_budget():
                evaluations = evaluate(self.eval_env, self.policies())
                for i, ev in enumerate(evaluations):
                    if not active[i]:
                        continue
                    results[i].evaluation = ev
                    results[i].success = ev.success
                    streak[i] = streak[i] + 1 if ev.success else 0
                    if streak[i] >= cfg.success_streak:
                        active[i] = False
                for runner in self.runners:
                    runner.alg.train_mode()
            for r in results:
                r.seconds = time.perf_counter() - started
            if progress is not None:
                progress(it, cfg.max_iterations, results)
        for i, runner in enumerate(self.runners):
            if results[i].evaluation.steps == 0:  # never evaluated (a budget under the interval)
                results[i].evaluation = evaluate(self.eval_env, self.policies())[i]
                results[i].success = results[i].evaluation.success
            if runner.logger.writer is not None:
                run_dir = Path(runner.logger.log_dir)
                runner.save(str(run_dir / "model.pt"))
                export_policy(runner, self.env, self.robot, run_dir)
                results[i].checkpoint = run_dir / "model.pt"
                runner.logger.stop_logging_writer()
        return results


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)[:80] or "motion"
