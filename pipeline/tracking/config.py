"""Tracking settings: the environment (BeyondMimic's terms with the paper's weights) and PPO.

Reward weights are the paper's. The standard deviations of the exponential kernels are BeyondMimic's for
angles; for lengths and speeds they are sized for a quadruped a third of a humanoid's size (BeyondMimic's
0.3 m for positions leaves a Go2's 5 cm errors 97 % of the reward: no signal where the gate judges). The
two terms the paper adds, anchor upward velocity and pitch rate, use our own.
"""

from __future__ import annotations

import functools
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Literal

from pydantic import ConfigDict

from pipeline.devices import check_device
from pipeline.robot.description import BEYONDMIMIC_TERMINATIONS, TerminationLimits

UNIVERSAL_WEIGHTS = Path(__file__).parent / "weights" / "universal.pt"  # the built-in universal tracker


@dataclass(frozen=True)
class RewardWeights:
    __pydantic_config__ = ConfigDict(extra="forbid")

    anchor_pos: float = 0.5
    anchor_ori: float = 0.8
    body_pos: float = 3.0
    body_ori: float = 1.5
    body_lin_vel: float = 0.1
    body_ang_vel: float = 0.3
    anchor_up_vel: float = 1.5
    anchor_pitch_rate: float = 1.8
    action_rate: float = -0.01
    joint_limit: float = -10.0
    self_collision: float = -10.0


@dataclass(frozen=True)
class RewardStds:
    __pydantic_config__ = ConfigDict(extra="forbid")

    anchor_pos: float = 0.15  # m, global (BeyondMimic: 0.3)
    anchor_ori: float = 0.4  # rad, global
    body_pos: float = 0.1  # m, bodies re-anchored (BeyondMimic: 0.3)
    body_ori: float = 0.4  # rad
    body_lin_vel: float = 0.5  # m/s (BeyondMimic: 1.0)
    body_ang_vel: float = 3.14  # rad/s
    anchor_up_vel: float = 0.5  # m/s
    anchor_pitch_rate: float = 1.0  # rad/s


@dataclass(frozen=True)
class EnvConfig:
    __pydantic_config__ = ConfigDict(extra="forbid")

    envs_per_motion: int = 4096  # parallel worlds per motion; motions packed together share one simulator
    # Reference frames ahead (policy steps) whose joints and anchor pose join the actor's observation, as a
    # general tracker's window of the future (GMT). The universal tracker is trained with these, so a
    # fine-tune from it must see the same: one default for both.
    future_frames: tuple[int, ...] = (5, 10, 25)
    sim_dt: float = 0.005
    decimation: int = 4  # 50 Hz policy
    # Constraint-solver caps, mjlab's for tracking; None keeps the robot model's own (MuJoCo's 100 iterations,
    # 50 line-search). On a GPU the solver loop runs until the slowest world converges: the caps give the env
    # 1.2× at 4,096 envs on an H100 (bench/README.md).
    solver_iterations: int | None = 10
    solver_ls_iterations: int | None = 20
    weights: RewardWeights = field(default_factory=RewardWeights)
    stds: RewardStds = field(default_factory=RewardStds)
    # When an episode ends: the robot description's limits, BeyondMimic's humanoid ones, or these.
    terminations: Literal["robot", "beyondmimic"] | TerminationLimits = "robot"
    # PD targets: the reference's joint angles + action_scale · action, so the untrained policy (action 0)
    # already follows the reference's joints and learning corrects for the dynamics; or, as BeyondMimic,
    # about the default pose.
    action_offset: Literal["reference", "default"] = "reference"
    # Observation noise (uniform half-widths), actor only.
    noise: bool = True
    noise_anchor_pos: float = 0.25
    noise_anchor_ori: float = 0.05
    noise_lin_vel: float = 0.5
    noise_ang_vel: float = 0.2
    noise_joint_pos: float = 0.01
    noise_joint_vel: float = 0.5
    # Reset randomisation about the reference state, pushes, physical randomisation.
    reset_pos: float = 0.05  # m, xy; z a fifth of it
    reset_rot: float = 0.1  # rad roll/pitch; yaw twice it
    reset_joint: float = 0.1  # rad
    reset_lin_vel: float = 0.2  # m/s
    reset_ang_vel: float = 0.2  # rad/s
    push_interval_s: tuple[float, float] = (1.0, 3.0)
    push_velocity: float = 0.5  # m/s added to the base, xy
    friction_range: tuple[float, float] = (0.3, 1.6)
    base_mass_scale: tuple[float, float] = (0.9, 1.2)
    # Adaptive start sampling (BeyondMimic): start times where episodes fail are drawn more often.
    sampling_bin_s: float = 1.0
    sampling_uniform_share: float = 0.1
    sampling_decay: float = 0.001  # EMA rate of the per-bin failure estimate
    soft_joint_limit: float = 0.9  # share of the joint range beyond which the limit penalty starts
    randomise: bool = True  # random start frames, reset noise, pushes; off for evaluation (from frame 0)
    randomise_physics: bool = True  # friction and base mass per episode; on in evaluation too
    # On a GPU, capture the whole step as one CUDA graph (H100: 1.7× at 1,024 envs, 1.05× at 4,096, where the
    # physics dominates; bench/README.md). Off, or off the GPU, the physics alone is one warp graph.
    cuda_graph: bool = True
    # Fuse the step's deterministic tensor arithmetic with torch.compile (inductor; Triton on a GPU, C++ on
    # the CPU). Costs a compile per process.
    compile: bool = False

    def __post_init__(self) -> None:
        if any(k < 1 for k in self.future_frames) or len(set(self.future_frames)) != len(self.future_frames):
            raise ValueError(f"future_frames must be distinct steps ahead (≥ 1), not {self.future_frames}")

    def evaluation(self, episodes: int) -> EnvConfig:
        """The gate's episodes: full length from frame 0, friction and mass randomised, observation noise
        on, no reset noise or pushes."""
        return replace(self, envs_per_motion=episodes, randomise=False)

    def deterministic(self, envs_per_motion: int = 1) -> EnvConfig:
        """From frame 0 with nothing random: the same episode every time."""
        return replace(self, envs_per_motion=envs_per_motion, noise=False, randomise=False, randomise_physics=False)

    def termination_limits(self, robot: TerminationLimits) -> TerminationLimits:
        if self.terminations == "robot":
            return robot
        return BEYONDMIMIC_TERMINATIONS if self.terminations == "beyondmimic" else self.terminations


@dataclass(frozen=True)
class PPOConfig:
    """The paper's PPO settings (rsl-rl-lib)."""

    __pydantic_config__ = ConfigDict(extra="forbid")

    hidden_dims: tuple[int, ...] = (512, 256, 128)
    # 1: the actor is one MLP; more: a mixture of that many expert MLPs of hidden_dims (pipeline.tracking.experts)
    experts: int = 1
    init_std: float = 1.0
    clip_param: float = 0.2
    entropy_coef: float = 0.005
    value_loss_coef: float = 1.0
    gamma: float = 0.99
    lam: float = 0.95
    learning_rate: float = 1e-3
    desired_kl: float = 0.01
    num_learning_epochs: int = 5
    num_mini_batches: int = 4
    num_steps_per_env: int = 24
    max_grad_norm: float = 1.0

    def __post_init__(self) -> None:
        if self.experts < 1:
            raise ValueError(f"experts must be ≥ 1 (1: one MLP), not {self.experts}")

    def runner_cfg(self) -> dict:
        """rsl-rl-lib's runner configuration."""
        model = {
            "class_name": "rsl_rl.models:MLPModel",
            "hidden_dims": list(self.hidden_dims),
            "activation": "elu",
            "obs_normalization": True,
        }
        actor = model if self.experts == 1 else {
            **model, "class_name": "pipeline.tracking.experts:MixtureModel", "experts": self.experts,
        }  # fmt: skip
        return {
            "num_steps_per_env": self.num_steps_per_env,
            "save_interval": 10**9,  # we save ourselves
            "obs_groups": {"actor": ["policy"], "critic": ["critic"]},
            "actor": {
                **actor,
                "distribution_cfg": {
                    "class_name": "rsl_rl.modules.distribution:GaussianDistribution",
                    "init_std": self.init_std,
                    "std_type": "scalar",
                },
            },
            "critic": dict(model),
            "algorithm": {
                "class_name": "rsl_rl.algorithms:PPO",
                "num_learning_epochs": self.num_learning_epochs,
                "num_mini_batches": self.num_mini_batches,
                "clip_param": self.clip_param,
                "gamma": self.gamma,
                "lam": self.lam,
                "value_loss_coef": self.value_loss_coef,
                "entropy_coef": self.entropy_coef,
                "learning_rate": self.learning_rate,
                "max_grad_norm": self.max_grad_norm,
                "use_clipped_value_loss": True,
                "schedule": "adaptive",
                "desired_kl": self.desired_kl,
            },
            "logger": "tensorboard",
            "check_for_nan": True,
        }


@dataclass(frozen=True)
class TrainConfig:
    __pydantic_config__ = ConfigDict(extra="forbid")

    max_iterations: int = 3000  # the budget cap: "not tracked within budget" beyond it
    time_budget_s: float | None = None  # wall-clock cap for the whole packed run
    eval_interval: int = 100  # iterations between evaluations (the gate's criteria, its episodes)
    success_streak: int = 2  # consecutive accepted evaluations that stop training (the motion is accepted)
    # Training stops as "plateaued" when the worst error's share of its limit has not fallen by
    # plateau_min_gain (relative) over the last plateau_evaluations evaluations.
    plateau_evaluations: int = 5
    plateau_min_gain: float = 0.05
    ppo: PPOConfig = field(default_factory=PPOConfig)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class TrackingSettings:
    """The tracking stage's settings for a batch: the environment, the training budget, where it runs and how
    tries are packed. The defaults are the paper's GPU budget; ``services.presets`` has the CPU-sized ones."""

    __pydantic_config__ = ConfigDict(extra="forbid")

    device: str = "auto"  # "auto": cuda where the worker has a GPU, else cpu (the try records which)
    env: EnvConfig = field(default_factory=EnvConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    pack: int = 4  # tries of one batch trained together in one simulator
    pack_wait_s: float = 2.0  # how long a try waits for others to fill its pack
    # Where each policy starts. "universal": the built-in universal tracker, judged as it is and fine-tuned from
    # where it falls short; "scratch": one policy per motion from the reference-following start; "auto": universal
    # wherever the batch's networks and window of the future are the universal tracker's, else scratch. On an H100
    # the universal start accepted 19 of 20 unseen programs in the minutes in which scratch accepted none; on the
    # 2-core VM it judges the README's first run in 3.5 minutes (bench/README.md, "Fine-tune against scratch").
    tracker: Literal["auto", "universal", "scratch"] = "auto"

    def __post_init__(self) -> None:
        check_device(self.device)
        if self.pack < 1 or self.pack_wait_s < 0:
            raise ValueError("pack must be ≥ 1 and pack_wait_s ≥ 0")
        if self.tracker == "universal":
            if not UNIVERSAL_WEIGHTS.exists():
                raise ValueError(
                    f"the universal tracker's weights are not in this checkout ({UNIVERSAL_WEIGHTS.name}): train "
                    "them with `unimo tracker train`, or use the tracker 'scratch'"
                )
            if (mismatch := self._universal_mismatch()) is not None:
                raise ValueError(f"{mismatch}; use the tracker 'scratch' to train other networks")

    @property
    def starts_from(self) -> Literal["universal", "scratch"]:
        """The tracker this batch's policies start from."""
        if self.tracker != "auto":
            return self.tracker
        return "universal" if UNIVERSAL_WEIGHTS.exists() and self._universal_mismatch() is None else "scratch"

    def _universal_mismatch(self) -> str | None:
        hidden_dims, experts, future_frames = _built_in_networks(UNIVERSAL_WEIGHTS)
        if tuple(self.env.future_frames) != future_frames:
            return (
                f"the universal tracker reads the reference {future_frames} steps ahead, not {self.env.future_frames}"
            )
        return network_mismatch(hidden_dims, experts, self.train.ppo)


def network_mismatch(hidden_dims: tuple[int, ...], experts: int, ppo: PPOConfig) -> str | None:
    """Why networks (``ppo``) cannot start from universal weights of ``hidden_dims`` and ``experts``, or None."""
    if (tuple(ppo.hidden_dims), ppo.experts) == (tuple(hidden_dims), experts):
        return None
    return (
        f"the universal tracker's networks are {tuple(hidden_dims)} with {experts} expert(s) in the actor, not "
        f"{tuple(ppo.hidden_dims)} with {ppo.experts}"
    )


@functools.cache
def _built_in_networks(path: Path) -> tuple[tuple[int, ...], int, tuple[int, ...]]:
    """The hidden layers, experts and future frames of universal weights at ``path``, read once a process."""
    import torch  # only where a batch may start from the universal tracker

    saved = torch.load(path, map_location="cpu", weights_only=True)
    recipe = saved["recipe"]
    return tuple(saved["hidden_dims"]), recipe["ppo"]["experts"], tuple(recipe["env"]["future_frames"])
