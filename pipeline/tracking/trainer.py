"""Training tracking policies to the gate's criterion: one PPO policy per motion, several motions sharing one
simulator; from scratch, or from the universal tracker's weights (``init``).

Each motion gets an rsl-rl-lib ``OnPolicyRunner`` (its PPO, models, TensorBoard logger, save and ONNX
export) built on a view of its slice of the shared env. ``OnPolicyRunner.learn`` steps an env of its
own, so the loop here is rsl-rl's (rollout → update → evaluate) driven in lockstep for all runners: one
simulator step serves every motion. Each evaluation (before training, then every ``eval_interval``) judges
every policy by the gate's criteria (``pipeline.tracking.criteria``); a motion stops learning when

- the criteria hold at ``success_streak`` evaluations in a row: accepted;
- its worst error has stopped falling (``plateau_evaluations``): rejected, "errors plateaued at ...";
- the budget is spent: accepted only if the last ``success_streak`` evaluations held, else "not tracked
  within budget".

From the universal tracker, the evaluations before any training come first, ``success_streak`` of them: a
motion they all accept is accepted as the universal policy performs it ("zero_shot", no iteration spent);
the others are fine-tuned from it by the rules above ("fine_tune"). Each result records its ``path``.
"""

from __future__ import annotations

import contextlib
import io
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import torch
from rsl_rl.runners import OnPolicyRunner

from pipeline.motion import Motion
from pipeline.robot.description import NEVER_TERMINATE
from pipeline.robot.model import Robot
from pipeline.tracking.config import EnvConfig, TrainConfig
from pipeline.tracking.criteria import ERRORS, PEAKS, WORST_SECOND, TrackingCriteria, Verdict, judge
from pipeline.tracking.env import TrackingEnv
from pipeline.tracking.evaluate import Evaluation, evaluate
from pipeline.tracking.experts import output_layers
from pipeline.tracking.export import export_policy
from pipeline.tracking.sim2sim import judge_replay, replay
from pipeline.tracking.universal_weights import UniversalWeights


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
    path_m: float  # how far the reference's root travels
    standing: dict[str, float]  # standing still's errors on the clip (the relative criterion's yardstick)
    accepted: bool = False
    stop: str = ""  # accepted, plateaued, budget, or export (its exported policy failed the replay)
    reason: str = ""  # a rejection's, in words
    iterations: int = 0
    evaluation: Evaluation = field(default_factory=Evaluation.empty)  # the last one
    verdict: Verdict | None = None  # the last one
    curve: list[dict[str, float]] = field(default_factory=list)  # per evaluation
    mean_reward: list[float] = field(default_factory=list)  # per iteration, per env step
    seconds: float = 0.0
    path: str = "scratch"  # scratch, zero_shot (the universal policy as it is) or fine_tune (from it)
    checkpoint: Path | None = None
    sim2sim: dict[str, float] = field(default_factory=dict)  # the exported policy replayed in plain MuJoCo

    def metrics(self) -> dict[str, object]:
        """What the stage records: the decision, its errors and limits, the learning curve."""
        v = self.verdict
        return {
            "accepted": self.accepted, "stop": self.stop, "path": self.path, "iterations": self.iterations,
            "train_seconds": self.seconds, **self.evaluation.summary(),
            "success_share": v.success_share if v else 0.0, "worst": v.worst if v else "",
            "worst_ratio": v.worst_ratio if v else None, "limits": v.limits if v else {},
            "standing": self.standing, "path_m": self.path_m, "curve": self.curve, **self.sim2sim,
        }  # fmt: skip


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
        criteria: TrackingCriteria | None = None,
        init: UniversalWeights | None = None,
    ):
        torch.manual_seed(seed)
        self.robot, self.motions, self.train_config, self.init = robot, motions, train_config, init
        self.criteria = criteria or TrackingCriteria()
        self.env = TrackingEnv(robot, motions, env_config, device, seed)
        self.eval_env = TrackingEnv(robot, motions, env_config.evaluation(self.criteria.episodes), device, seed + 1)
        self.log_dir = Path(log_dir) if log_dir else None
        if init is not None:
            init.check_fits(self.env, train_config.ppo)
        self.runners = []
        for i, motion in enumerate(motions):
            run_dir = str(self.log_dir / _safe(motion.name or f"motion{i}")) if self.log_dir else None
            with contextlib.redirect_stdout(io.StringIO()):  # rsl-rl prints the models it builds
                runner = OnPolicyRunner(MotionSlice(self.env, i), train_config.ppo.runner_cfg(), run_dir, device)
            if init is not None:
                init.load_into(runner)
            else:
                start_near_zero(runner)
            self.runners.append(runner)
        self.device = self.env.device
        self.standing = standing_errors(robot, motions, env_config, device)

    def policies(self) -> list[Callable]:
        return [r.alg.get_policy() for r in self.runners]

    def train(
        self,
        progress: Callable[[int, int, list[TrackingResult]], None] | None = None,
        checkpoint: Path | None = None,
        checkpoint_every_s: float = 180.0,
    ) -> list[TrackingResult]:
        """rsl-rl's learn loop for every motion in lockstep: evaluate, then rollout → update → (every
        eval_interval) evaluate, until each motion has met a stopping rule; then save and export. With a
        ``checkpoint`` path the run resumes from it if it exists and writes it every few minutes and at the end
        (``time_budget_s`` is then this call's share of a run spread over several)."""
        cfg = self.train_config
        self.results = [
            TrackingResult(m.name, path, standing)
            for m, path, standing in zip(self.motions, self.env.ref.path_length, self.standing, strict=True)
        ]
        self.active = [True] * len(self.motions)
        self._started = time.perf_counter()
        self._start_logging()
        it = self._resume(checkpoint) if checkpoint is not None and checkpoint.exists() else 0
        last_save = time.perf_counter()

        def in_budget() -> bool:
            return cfg.time_budget_s is None or time.perf_counter() - self._started < cfg.time_budget_s

        if it == 0:
            for _ in range(cfg.success_streak if self.init is not None else 1):
                self._evaluate(0)
            for r in self.results:
                r.path = "scratch" if self.init is None else ("zero_shot" if r.accepted else "fine_tune")
        obs = self.env.get_observations()
        while it < cfg.max_iterations and any(self.active) and in_budget():
            obs, reward_per_step, collect_s = self._rollout(obs)
            self._update(it, reward_per_step, collect_s)
            it += 1
            if it % cfg.eval_interval == 0 or it == cfg.max_iterations or not in_budget():
                self._evaluate(it)
            for r, active in zip(self.results, self.active, strict=True):
                if active:
                    r.seconds = self._elapsed_before + time.perf_counter() - self._started
            if progress is not None:
                progress(it, cfg.max_iterations, self.results)
            if checkpoint is not None and time.perf_counter() - last_save > checkpoint_every_s:
                self.save_state(checkpoint, it)
                last_save = time.perf_counter()
        if checkpoint is not None:
            self.save_state(checkpoint, it)
        if it >= cfg.max_iterations or not any(self.active):  # the run is over (not just this call's share)
            self._finish()
        return self.results

    _elapsed_before = 0.0  # seconds of earlier calls of a resumed run

    def save_state(self, path: Path, it: int) -> None:
        """Everything a later call needs to go on: weights (float16: the optimiser's moments rebuild in a few
        iterations; the file stays small enough to carry between machines) and every motion's record."""
        runners = [
            {name: {k: v.half() if v.is_floating_point() else v for k, v in module.state_dict().items()}
             for name, module in (("actor", r.alg.actor), ("critic", r.alg.critic))}
            for r in self.runners
        ]  # fmt: skip
        kept = ("accepted", "stop", "path", "reason", "iterations", "curve", "mean_reward", "seconds")
        record = [
            {k: getattr(r, k) for k in kept}
            | {"episodes": list(r.evaluation.episodes), "eval_reward": r.evaluation.mean_reward}
            for r in self.results
        ]
        tmp = Path(f"{path}.tmp")
        torch.save({"iteration": it, "active": self.active, "runners": runners, "results": json.dumps(record)}, tmp)
        tmp.replace(path)

    def _resume(self, path: Path) -> int:
        state = torch.load(path, map_location=self.device, weights_only=True)
        if len(state["runners"]) != len(self.runners):
            raise ValueError(f"{path} is the state of {len(state['runners'])} motions, not {len(self.runners)}")
        for runner, saved in zip(self.runners, state["runners"], strict=True):
            for name, module in (("actor", runner.alg.actor), ("critic", runner.alg.critic)):
                module.load_state_dict({k: v.to(module.state_dict()[k].dtype) for k, v in saved[name].items()})
        self.active = list(state["active"])
        for result, saved in zip(self.results, json.loads(state["results"]), strict=True):
            result.evaluation = Evaluation(tuple(saved.pop("episodes")), saved.pop("eval_reward"))
            for key, value in saved.items():
                setattr(result, key, value)
            episodes = list(result.evaluation.episodes)
            if episodes:
                try:
                    result.verdict = judge(episodes, self.criteria, result.path_m, result.standing)
                except KeyError as exc:
                    raise ValueError(f"{path} is of an older gate (episodes lack {exc}); start afresh") from exc
        self._elapsed_before = max((r.seconds for r in self.results), default=0.0)
        return int(state["iteration"])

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

    def _evaluate(self, it: int) -> None:
        """Judge every active policy; stop those that are accepted or whose errors have plateaued."""
        cfg, crit = self.train_config, self.criteria
        for i, ev in enumerate(evaluate(self.eval_env, self.policies())):
            if not self.active[i]:
                continue
            r = self.results[i]
            verdict = judge(list(ev.episodes), crit, r.path_m, r.standing)
            r.evaluation, r.verdict = ev, verdict
            score = verdict.worst_ratio + (1.0 - verdict.completed_share)  # lower is better
            r.curve.append({
                "iteration": it, "seconds": self._elapsed_before + time.perf_counter() - self._started,
                "accepted": verdict.accepted,
                "success_share": verdict.success_share, "score": score, **ev.summary(),
            })  # fmt: skip
            recent = [c["accepted"] for c in r.curve[-cfg.success_streak :]]
            if len(recent) == cfg.success_streak and all(recent):
                self.active[i], r.accepted, r.stop = False, True, "accepted"
            elif not verdict.accepted and _plateaued(
                [c["score"] for c in r.curve], cfg.plateau_evaluations, cfg.plateau_min_gain
            ):
                self.active[i], r.stop = False, "plateaued"
                r.reason = f"errors plateaued: {verdict.reason} (after {it} iterations)"
        for runner in self.runners:
            runner.alg.train_mode()

    def _finish(self) -> None:
        """The budget's verdict for motions still learning, then save and export every policy."""
        for r, active in zip(self.results, self.active, strict=True):
            if not active:
                continue
            recent = [c["accepted"] for c in r.curve[-self.train_config.success_streak :]]
            r.accepted = len(recent) == self.train_config.success_streak and all(recent)
            r.stop = "accepted" if r.accepted else "budget"
            if not r.accepted:
                why = r.verdict.reason if r.verdict and not r.verdict.accepted else "it was not accepted twice in a row"
                r.reason = f"not tracked within budget: {why} (after {r.iterations} iterations)"
        for result, runner, motion in zip(self.results, self.runners, self.motions, strict=True):
            if runner.logger.writer is not None:
                run_dir = Path(runner.logger.log_dir)
                runner.save(str(run_dir / "model.pt"))
                export_policy(runner, self.env, self.robot, run_dir)
                result.checkpoint = run_dir / "model.pt"
                runner.logger.stop_logging_writer()
                if result.accepted:
                    self._judge_export(result, run_dir, motion)

    def _judge_export(self, result: TrackingResult, run_dir: Path, motion: Motion) -> None:
        """What is published is what must perform it: the exported ONNX, replayed outside the training
        simulator (``pipeline.tracking.sim2sim``), within the gate's absolute limits."""
        decision = judge_replay(replay(run_dir, self.robot, motion), self.criteria, result.path_m)
        result.sim2sim = decision.scores
        if not decision.passed:
            result.accepted, result.stop, result.reason = False, "export", decision.reason


def start_near_zero(runner: OnPolicyRunner) -> None:
    """The actor's mean action starts at ≈ 0: with reference-offset actions the untrained policy then follows
    the reference's joints, and learning starts from that instead of from random offsets."""
    with torch.no_grad():
        for last in output_layers(runner.alg.get_policy().mlp):
            last.weight.mul_(0.01)
            last.bias.zero_()


def _plateaued(scores: list[float], window: int, min_gain: float) -> bool:
    """The best of the last ``window`` evaluations is not ``min_gain`` better than the best before them."""
    if len(scores) <= window:
        return False
    before, recent = min(scores[:-window]), min(scores[-window:])
    return recent > (1.0 - min_gain) * before


def standing_errors(robot: Robot, motions: list[Motion], env_config: EnvConfig, device: str) -> list[dict[str, float]]:
    """Each motion's errors when the robot stands still through all of it (PD about the default pose, nothing
    random, no terminations: cut short, a baseline would look closer to the reference than it is)."""
    still = replace(
        env_config.deterministic(), action_offset="default", terminations=NEVER_TERMINATE, cuda_graph=False,
        compile=False,
    )  # fmt: skip
    env = TrackingEnv(robot, motions, still, device)
    zero = lambda obs: torch.zeros(obs.shape[0], env.num_actions, device=env.device)  # noqa: E731
    names = (*ERRORS, *WORST_SECOND.values(), *PEAKS)
    return [{k: ev.mean(k) for k in names} for ev in evaluate(env, [zero] * len(motions))]


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)[:80] or "motion"
