"""The universal tracker: one PPO policy for every motion of a corpus, conditioned on the reference (the
BeyondMimic observations and a window of future frames, ``EnvConfig.future_frames``), as GMT does for humanoids.

Every world of one simulator draws its motion at each reset, more often the motions (and, within a motion, the
times) where episodes fail (``AdaptiveSampler``). rsl-rl's own learning loop drives it, in chunks of a few
iterations so that a run can stop for its time budget, checkpoint, and resume in a later call or session. Every
``eval_interval`` iterations the policy is judged zero-shot, by the gate's criteria, on held-out motions it
never trains on.

The gate starts from what ``export`` writes (``UniversalWeights``): a motion the universal policy already tracks
is accepted as it is, any other is fine-tuned from these weights (``TrackingTrainer``'s ``init``).
"""

from __future__ import annotations

import contextlib
import io
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import torch
from pydantic import ConfigDict, TypeAdapter
from rsl_rl.runners import OnPolicyRunner

from pipeline.motion import Motion
from pipeline.robot.model import Robot
from pipeline.tracking.config import EnvConfig, PPOConfig
from pipeline.tracking.corpus import CorpusSettings, make_corpus
from pipeline.tracking.criteria import TrackingCriteria, judge
from pipeline.tracking.env import TrackingEnv
from pipeline.tracking.evaluate import evaluate
from pipeline.tracking.trainer import standing_errors, start_near_zero
from pipeline.tracking.universal_weights import UniversalWeights

CHUNK = 10  # iterations between checks of the time budget and the checkpoint clock


@dataclass(frozen=True)
class UniversalSettings:
    """The universal tracker's recipe: its corpus, the held-out motions it is judged on, the simulator and PPO.
    The env and PPO defaults are the per-motion gate's, so that a fine-tune from these weights is that gate's
    training from a better start."""

    __pydantic_config__ = ConfigDict(extra="forbid")

    corpus: CorpusSettings = field(default_factory=CorpusSettings)
    held_out: CorpusSettings = field(default_factory=lambda: CorpusSettings(programs=20, seed=1_000_003))
    worlds: int = 8192
    env: EnvConfig = field(default_factory=EnvConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    iterations: int = 3000
    eval_interval: int = 50

    def __post_init__(self) -> None:
        if self.worlds < 1 or self.iterations < 1 or self.eval_interval < 1:
            raise ValueError("worlds, iterations and eval_interval must be ≥ 1")

    @staticmethod
    def load(
        path: Path | None = None, programs: int | None = None, worlds: int | None = None, iterations: int | None = None
    ) -> UniversalSettings:
        """The recipe from a JSON file (unknown keys refused; none: the defaults), with a command line's overrides."""
        s = TypeAdapter(UniversalSettings).validate_python(json.loads(path.read_text()) if path else {})
        if programs is not None:
            s = replace(s, corpus=replace(s.corpus, programs=programs))
        return replace(s, worlds=worlds or s.worlds, iterations=iterations or s.iterations)


class UniversalTrainer:
    def __init__(
        self,
        robot: Robot,
        motions: list[Motion],
        held_out: list[Motion],
        settings: UniversalSettings,
        device: str = "cpu",
        seed: int = 0,
        criteria: TrackingCriteria | None = None,
    ):
        torch.manual_seed(seed)
        self.robot, self.settings, self.criteria = robot, settings, criteria or TrackingCriteria()
        self.device = device
        self.env = TrackingEnv(robot, motions, settings.env, device, seed, worlds=settings.worlds)
        self.held_out = held_out
        self.eval_env = TrackingEnv(robot, held_out, settings.env.evaluation(self.criteria.episodes), device, seed + 1)
        self.standing = standing_errors(robot, held_out, settings.env, device)
        with contextlib.redirect_stdout(io.StringIO()):  # rsl-rl prints the models it builds
            self.runner = OnPolicyRunner(self.env, settings.ppo.runner_cfg(), None, device)
        start_near_zero(self.runner)
        self.iteration, self.seconds = 0, 0.0
        self.curve: list[dict] = []

    def train(
        self,
        time_budget_s: float | None = None,
        checkpoint: Path | None = None,
        checkpoint_every_s: float = 180.0,
        progress: Callable[[int, int, dict | None], None] | None = None,
    ) -> list[dict]:
        """Train until ``settings.iterations`` or this call's ``time_budget_s``, but at least one chunk of
        iterations a call (the first evaluation alone can take a CPU's whole budget); with a ``checkpoint`` path,
        resume from it if it exists and write it every few minutes and at the end. Returns the evaluation curve."""
        s = self.settings
        if checkpoint is not None and checkpoint.exists():
            self._resume(checkpoint)
        started, last_save = time.perf_counter(), time.perf_counter()
        seconds_before, first = self.seconds, self.iteration
        if self.iteration == 0 and not self.curve:
            self.curve.append(self.evaluate())
        while self.iteration < s.iterations:
            spent = time.perf_counter() - started
            if time_budget_s is not None and self.iteration > first and spent >= time_budget_s:
                break
            to_eval = s.eval_interval - self.iteration % s.eval_interval
            chunk = min(CHUNK, to_eval, s.iterations - self.iteration)
            self.runner.learn(chunk)
            self.iteration += chunk
            self.seconds = seconds_before + time.perf_counter() - started
            point = None
            if self.iteration % s.eval_interval == 0 or self.iteration == s.iterations:
                point = self.evaluate()
                self.curve.append(point)
            if progress is not None:
                progress(self.iteration, s.iterations, point)
            if checkpoint is not None and time.perf_counter() - last_save > checkpoint_every_s:
                self.save_state(checkpoint)
                last_save = time.perf_counter()
        if checkpoint is not None:
            self.save_state(checkpoint)
        return self.curve

    def evaluate(self) -> dict:
        """Zero-shot on the held-out motions, by the gate's criteria over its randomised episodes."""
        rows = self._judge(self.eval_env, self.held_out, self.standing)
        mean = lambda key: sum(r[key] for r in rows) / len(rows)  # noqa: E731
        keys = ("mpjpe_deg", "mbpe_mm", "mrpe_cm", "mroe_deg", "completed")
        return {
            "iteration": self.iteration,
            "seconds": self.seconds,
            "accepted_share": mean("accepted"),
            **{k: mean(k) for k in keys},
            "motions": rows,
        }

    def zero_shot(self, motions: list[Motion]) -> list[dict]:
        """The policy as it stands on other motions (the mocap clips, evaluation only), judged as the gate would."""
        env = TrackingEnv(self.robot, motions, self.settings.env.evaluation(self.criteria.episodes), self.device)
        return self._judge(env, motions, standing_errors(self.robot, motions, self.settings.env, self.device))

    def _judge(self, env: TrackingEnv, motions: list[Motion], standing: list[dict[str, float]]) -> list[dict]:
        policy = self.runner.alg.get_policy()
        policy.eval()
        rows = []
        for motion, ev, path, still in zip(motions, evaluate(env, [policy] * len(motions)), env.ref.path_length,
                                           standing, strict=True):  # fmt: skip
            verdict = judge(list(ev.episodes), self.criteria, path, still)
            rows.append({"name": motion.name, "accepted": verdict.accepted, "reason": verdict.reason, **ev.summary()})
        self.runner.alg.train_mode()
        return rows

    def save_state(self, path: Path) -> None:
        """Everything a later call needs: rsl-rl's state (weights and optimiser), the adaptive sampler's failure
        estimates, the iteration, the time spent and the curve."""
        state = {
            "alg": self.runner.alg.save(),
            "failures": self.env.sampler.failures.cpu(),
            "iteration": self.iteration,
            "seconds": self.seconds,
            "curve": self.curve,
            "recipe": asdict(self.settings),
        }
        tmp = Path(f"{path}.tmp")
        torch.save(state, tmp)
        tmp.replace(path)

    def _resume(self, path: Path) -> None:
        state = torch.load(path, map_location=self.env.device, weights_only=False)
        if state["recipe"] != asdict(self.settings):
            raise ValueError(f"{path} is the state of another recipe; start afresh or use its settings")
        self.runner.alg.load(state["alg"], None, strict=True)
        self.env.sampler.failures.copy_(state["failures"].to(self.env.device))
        self.iteration, self.seconds, self.curve = state["iteration"], state["seconds"], state["curve"]

    def export(self, path: Path) -> Path:
        """The gate's weights (float16: a few MB in the repository) with their recipe and training record."""
        last = {k: v for k, v in self.curve[-1].items() if k != "motions"} if self.curve else {}
        trained = {"iterations": self.iteration, "seconds": self.seconds, "motions": len(self.env.ref.names),
                   "frames": int(self.env.ref.length.sum()), "held_out": last}  # fmt: skip
        weights = UniversalWeights(
            _half(self.runner.alg.actor),
            _half(self.runner.alg.critic),
            self.env.observation_sizes(),
            tuple(self.settings.ppo.hidden_dims),
            asdict(self.settings) | {"trained": trained},
        )
        return weights.save(path)


def _half(module: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.half() if v.is_floating_point() else v for k, v in module.state_dict().items()}


@dataclass
class UniversalRun:
    trainer: UniversalTrainer
    curve: list[dict]
    done: bool  # the run's iterations are spent
    weights: Path  # exported after every call: where training has got to (its record says how far)


def train_universal(
    robot: Robot,
    settings: UniversalSettings,
    state: Path,
    out: Path,
    minutes: float | None = None,
    device: str = "cpu",
    workers: int = 1,
    say: Callable[[str], None] = print,
    progress: Callable[[int, int, dict | None], None] | None = None,
    corpus_cache: Path | None = None,
) -> UniversalRun:
    """One call of a universal run (the recipe): choreograph the corpus and the held-out motions (or read them from
    ``corpus_cache``), train from ``state`` (resumed if present) for what is left of ``minutes`` (the whole call's
    share, the corpus included, so that a call on a lent machine ends when it was planned to), export the weights
    to ``out``."""
    started = time.perf_counter()
    corpus = make_corpus(robot, settings.corpus, workers=workers, cache=corpus_cache)
    held = make_corpus(robot, settings.held_out, workers=workers, cache=corpus_cache)
    say(
        f"corpus: {len(corpus.motions)} motions ({corpus.frames} frames; left out {corpus.refused or 'none'}), "
        f"held out {len(held.motions)}; {time.perf_counter() - started:.0f} s"
    )
    trainer = UniversalTrainer(robot, corpus.motions, held.motions, settings, device)
    say(f"{trainer.env} ready; {time.perf_counter() - started:.0f} s")
    state.parent.mkdir(parents=True, exist_ok=True)
    budget = None if minutes is None else minutes * 60 - (time.perf_counter() - started)
    curve = trainer.train(budget, state, progress=progress)
    return UniversalRun(trainer, curve, trainer.iteration >= settings.iterations, trainer.export(out))
