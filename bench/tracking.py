"""Tracking figures: env steps per second next to raw mujoco_warp stepping, and training to success.

    .venv/bin/python bench/tracking.py throughput [--envs 4096] [--device cuda]
    .venv/bin/python bench/tracking.py train [--envs-per-motion 1024] [--minutes 8] [--json out.json]
    .venv/bin/python bench/tracking.py ops [--device cpu]   # tensor kernels per step, physics aside

`throughput` steps the same PD model and world count (a) raw, mujoco_warp's step × decimation as one
warp graph, standing and with random PD targets, and (b) through TrackingEnv (observations, rewards,
terminations, resets), with random actions; env steps are policy steps × envs. `train` is the tracking
gate on the AI4Animation mocap clips (../shared/data/ai4animation_go2, evaluation only) and four
choreographed clips packed on one device: the infeasible set's decisions, standing still judged on each
clip, then one policy each trained to criterion (accepted, plateaued or the budget), resumable with --state.
`--motions-from held-out|both` trains the universal tracker's held-out programs instead or as well, and
`--tracker universal` starts every policy from the built-in universal weights (zero-shot, else fine-tuned);
the run ends with the device seconds per accepted motion, so both starts can be compared on one card.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import time
from dataclasses import replace
from pathlib import Path

import torch
from shared_data import MOCAP  # bench/shared_data.py, beside this script
from torch.utils._python_dispatch import TorchDispatchMode

import pipeline  # noqa: F401
from pipeline.generation.choreography import Choreographer
from pipeline.generation.defects import infeasible_set
from pipeline.motion.formats.ai4animation import read_ai4animation
from pipeline.prompts.proposal import parse_prompt
from pipeline.robot.model import load_robot
from pipeline.tracking.config import UNIVERSAL_WEIGHTS, EnvConfig, TrainConfig
from pipeline.tracking.corpus import make_corpus
from pipeline.tracking.criteria import TrackingCriteria, judge
from pipeline.tracking.env import TrackingEnv
from pipeline.tracking.feasibility import check_reference
from pipeline.tracking.trainer import TrackingTrainer
from pipeline.tracking.universal import UniversalSettings
from pipeline.tracking.universal_weights import UniversalWeights

CHOREOGRAPHED = ["sit down", "bow", "turn around", "walk forward"]


def header(device: str) -> str:
    from importlib.metadata import version

    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    card = torch.cuda.get_device_name() if device == "cuda" else platform.processor() or "cpu"
    versions = ", ".join(f"{p} {version(p)}" for p in ("torch", "warp-lang", "mujoco", "mujoco-warp", "rsl-rl-lib"))
    return f"card {card}; {versions}; commit {commit}"


def sync(device: str) -> None:
    if device == "cuda":
        torch.cuda.synchronize()


def _env_rate(env: TrackingEnv, steps: int, device: str) -> float:
    actions = torch.zeros(env.num_envs, env.num_actions, device=env.device)
    for _ in range(10):  # includes the capture, when there is one
        env.step(actions.normal_(0, 0.5))
    sync(device)
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(actions.normal_(0, 0.5))
    sync(device)
    return steps * env.num_envs / (time.perf_counter() - t0)


def _physics_rate_inside(env: TrackingEnv, steps: int) -> tuple[float, float]:
    """Op-by-op env steps on CUDA, with CUDA events around each step's physics: the env's rate, and the
    rate of raw mujoco_warp stepping the very states, targets and randomisation the env gives it."""
    step, spans = env.sim.step, []

    def timed(targets: torch.Tensor) -> None:
        start, end = torch.cuda.Event(enable_timing=True), torch.cuda.Event(enable_timing=True)
        start.record()
        step(targets)
        end.record()
        spans.append((start, end))

    env.sim.step = timed
    rate = _env_rate(env, steps, "cuda")
    torch.cuda.synchronize()
    physics_s = sum(a.elapsed_time(b) for a, b in spans[-steps:]) / 1000
    env.sim.step = step
    return rate, steps * env.num_envs / physics_s


def _raw_rate(env: TrackingEnv, steps: int, device: str, spread: float) -> float:
    """mujoco_warp alone: the decimated physics as one warp graph, PD targets about the default pose with
    ``spread`` like the env's random actions (falls and contacts cost work), no resets."""
    sim = env.sim
    sim.set_state(torch.ones(env.num_envs, dtype=torch.bool, device=env.device),
                  env.ref.root_state[env.ref.index(env.motion_of, torch.zeros_like(env.frame))],
                  *(torch.zeros(env.num_envs, n, device=env.device) for n in (3, 3, env.num_actions)))  # fmt: skip
    noise = torch.zeros(env.num_envs, env.num_actions, device=env.device)

    def targets() -> torch.Tensor:
        return env.default_joint_pos + env.action_scale * noise.normal_(0, spread)

    for _ in range(10):
        sim.step(targets())
    sync(device)
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step(targets())
    sync(device)
    return steps * env.num_envs / (time.perf_counter() - t0)


def _captured_matches_eager(robot, motion, base: EnvConfig, envs: int, device: str, steps: int = 60) -> float:
    """Largest observation difference between a captured and an op-by-op env over the same steps
    (deterministic settings: evaluation config, the same actions)."""
    config = base.evaluation(envs)
    a, b = (TrackingEnv(robot, [motion], replace(config, cuda_graph=on), device) for on in (True, False))
    g = torch.Generator(device=a.device).manual_seed(0)
    worst = 0.0
    for _ in range(steps):
        actions = torch.randn(envs, a.num_actions, device=a.device, generator=g) * 0.5
        obs_a, obs_b = a.step(actions)[0]["critic"], b.step(actions)[0]["critic"]
        worst = max(worst, float((obs_a - obs_b).abs().max()))
    return worst


def _robot_and_dance():
    """The Go2 and the choreographed clip the throughput figures step."""
    robot = load_robot("go2")
    return robot, Choreographer(robot)(parse_prompt("dance"), seed=0).motion


class _KernelCount(TorchDispatchMode):
    """Counts the tensor ops that launch a kernel on a GPU (views and bookkeeping left out)."""

    def __init__(self):
        super().__init__()
        self.ops = 0

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        view = any(r.alias_info is not None and not r.alias_info.is_write for r in func._schema.returns)
        if not view and func.overloadpacket.__name__ not in ("detach", "lift_fresh", "_local_scalar_dense", "empty"):
            self.ops += 1
        return func(*args, **(kwargs or {}))


def kernel_ops(args) -> dict:
    """Tensor kernels in one env step, physics left out: on a GPU the step's own cost is roughly these
    launches (the capture replays them back to back), so this CPU count is a proxy for it."""
    robot, motion = _robot_and_dance()
    env = TrackingEnv(robot, [motion], EnvConfig(envs_per_motion=args.envs), args.device)
    actions = torch.zeros(env.num_envs, env.num_actions, device=env.device)
    env.step(actions)
    env.sim.step = lambda targets: None
    count = _KernelCount()
    with count:
        env.step(actions)
    print(f"{count.ops} tensor kernels per env step (physics aside), {args.envs} envs on {args.device}")
    return {"kernels_per_step": count.ops}


def throughput(args) -> dict:
    """Prints each figure as it is measured (a lent machine can be taken back mid-run)."""
    robot, motion = _robot_and_dance()
    config = EnvConfig(envs_per_motion=args.envs, solver_iterations=args.solver_iterations,
                       solver_ls_iterations=args.solver_ls_iterations, compile=args.compile)  # fmt: skip
    env = TrackingEnv(robot, [motion], replace(config, cuda_graph=True), args.device)
    solver = env.sim.mj_model.opt.iterations
    print(f"{args.envs} envs, solver ≤ {solver} iterations{', compiled terms' if args.compile else ''}, "
          f"× {env.cfg.decimation} physics steps an env step", flush=True)  # fmt: skip
    standing = _raw_rate(env, args.steps, args.device, spread=0.0)
    random_targets = _raw_rate(env, args.steps, args.device, spread=0.5)
    print(f"  raw mujoco_warp: {standing:,.0f} env-steps/s standing, {random_targets:,.0f} with random targets",
          flush=True)  # fmt: skip
    raw = max(standing, random_targets)  # the stricter reference for the env's share
    full = _env_rate(env, args.steps, args.device)
    step_kind = "one CUDA graph a step" if env.captured else "no capture" if args.device != "cuda" else "capture FAILED"
    print(f"  TrackingEnv ({step_kind}): {full:,.0f} env-steps/s = {100 * full / raw:.0f} % of raw standing, "
          f"{100 * full / random_targets:.0f} % of raw with random targets", flush=True)  # fmt: skip
    out = {"envs": args.envs, "solver_iterations": solver, "compile": args.compile, "raw_env_steps_per_s": raw,
           "raw_standing": standing, "raw_random_targets": random_targets, "env_steps_per_s": full,
           "share_of_raw": full / raw, "captured": env.captured}  # fmt: skip
    if args.device != "cuda":
        return out
    eager_env = TrackingEnv(robot, [motion], replace(config, cuda_graph=False), args.device)
    eager, inside = _physics_rate_inside(eager_env, args.steps)
    print(f"  op by op: {eager:,.0f} env-steps/s; raw mujoco_warp in the env's own states (CUDA events about its "
          f"physics) {inside:,.0f}, so TrackingEnv = {100 * full / inside:.0f} % of it", flush=True)  # fmt: skip
    # The step without its decimated physics: what the env's own tensor work costs (captured, like the full step).
    no_physics = TrackingEnv(robot, [motion], replace(config, cuda_graph=True), args.device)
    no_physics.sim.step = lambda targets: None
    torch_only = _env_rate(no_physics, args.steps, args.device)
    own = full / torch_only  # time per env step without the physics over the time with it
    print(f"  the step without physics: {torch_only:,.0f} env-steps/s, so the env's own work is {100 * own:.0f} % "
          f"of its step", flush=True)  # fmt: skip
    diff = _captured_matches_eager(robot, motion, config, min(args.envs, 256), args.device)
    print(f"  captured vs op-by-op observations differ by ≤ {diff:.2e}", flush=True)
    out.update(eager_env_steps_per_s=eager, no_physics_env_steps_per_s=torch_only, own_share_of_step=own,
               raw_in_env_states=inside, share_of_raw_in_env_states=full / inside,
               captured_vs_eager_max_obs_diff=diff)  # fmt: skip
    return out


def gate_motions(robot) -> list:
    mocap = [p for p in sorted(MOCAP.glob("*.txt")) if p.name != "LICENSE.txt"]
    motions = [replace(read_ai4animation(p), name=f"mocap:{p.stem}") for p in mocap]
    choreographer = Choreographer(robot)
    for text in CHOREOGRAPHED:
        motions.append(replace(choreographer(parse_prompt(text), seed=0).motion, name=f"sim:{text}"))
    return motions


def held_out_motions(robot, workers: int) -> list:
    """The universal tracker's held-out programs (seeds it never trained on), by its recipe."""
    return make_corpus(robot, UniversalSettings().held_out, workers=workers).motions


MOTION_SETS = {
    "gate": lambda robot, workers: gate_motions(robot),
    "held-out": held_out_motions,
    "both": lambda robot, workers: gate_motions(robot) + held_out_motions(robot, workers),
}


def train(args) -> dict:
    """The tracking gate on the six mocap clips and four choreographed ones: the infeasible set's decisions,
    standing still judged on every clip, then training to criterion (resumable across calls with --state)."""
    robot = load_robot("go2")
    criteria = TrackingCriteria()
    wave = Choreographer(robot)(parse_prompt("wave your left paw"), seed=0).motion
    infeasible = [{"motion": m.name, "reason": check_reference(robot, m).reason} for m in infeasible_set(robot, wave)]
    for row in infeasible:
        print(f"infeasible {row['motion']:10s} {'rejected' if row['reason'] else 'ACCEPTED'}: {row['reason']}")
    motions = MOTION_SETS[args.motions_from](robot, args.workers)[: args.motions]
    env = EnvConfig(
        envs_per_motion=args.envs_per_motion, cuda_graph=args.cuda_graph, compile=args.compile,
        solver_iterations=args.solver_iterations, solver_ls_iterations=args.solver_ls_iterations,
    )  # fmt: skip
    budget = 60 * args.minutes
    train_config = TrainConfig(max_iterations=args.iterations, eval_interval=args.eval_interval, time_budget_s=budget)
    init = UniversalWeights.load(UNIVERSAL_WEIGHTS) if args.tracker == "universal" else None
    trainer = TrackingTrainer(
        robot, motions, env, train_config, args.device, args.log_dir, criteria=criteria, init=init
    )
    standing = []
    for m, errors, path in zip(motions, trainer.standing, trainer.env.ref.path_length, strict=True):
        verdict = judge([dict(errors, completed=1.0)], criteria, path, errors)
        standing.append({"motion": m.name, "accepted": verdict.accepted, "reason": verdict.reason, **errors})
        print(f"standing still on {m.name:34s} {'ACCEPTED' if verdict.accepted else 'rejected'} {verdict.reason[:90]}")
    start = time.perf_counter()

    def report(it, total, results):
        if it % 25 == 0:
            line = " ".join(
                f"{(r.curve[-1]['score'] if r.curve else 0):.2f}{'*' if r.accepted else ''}" for r in results
            )
            print(f"it {it} {time.perf_counter() - start:6.0f} s  score {line}", flush=True)

    results = trainer.train(report, checkpoint=args.state)
    rows = []
    for r in results:
        first_pass = next((c["seconds"] / 60 for c in r.curve if c["accepted"]), None)
        rows.append({
            "motion": r.name, "accepted": r.accepted, "path": r.path, "stop": r.stop or "running",
            "iterations": r.iterations,
            "minutes": r.seconds / 60, "minutes_to_first_pass": first_pass, **r.evaluation.summary(),
            "reason": r.reason, "sim2sim": r.sim2sim, "curve": r.curve,
        })  # fmt: skip
    print(f"{'motion':36s} {'ok':>3s} {'stop':>9s} {'iters':>6s} {'min':>5s} {'MPJPE°':>7s} {'MBPEmm':>7s} "
          f"{'MRPEcm':>7s} {'MROE°':>6s}  reason")  # fmt: skip
    for row in rows:
        ok = "yes" if row["accepted"] else "no"
        print(
            f"{row['motion'][:36]:36s} {ok:>3s} {row['stop']:>9s} {row['iterations']:6d} {row['minutes']:5.1f} "
            f"{row['mpjpe_deg']:7.2f} {row['mbpe_mm']:7.1f} {row['mrpe_cm']:7.2f} {row['mroe_deg']:6.2f}  "
            f"{row['reason'][:80]}"
        )
    wall = time.perf_counter() - start
    print(f"{len(motions)} motions × {args.envs_per_motion} envs on one device, {wall / 60:.1f} min")
    cost = _cost(rows, args.tracker, wall)
    print(", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in cost.items()))
    return {"tracker": args.tracker, "infeasible": infeasible, "standing": standing, "rows": rows, "cost": cost}


def _cost(rows: list[dict], tracker: str, wall_s: float) -> dict:
    """What the accepted motions cost in device time: this call's wall time (evaluations, training and exports of
    every motion packed in its simulator) per accepted motion, and the median accepted motion's training time.
    A zero-shot acceptance trains for no time; its cost is its share of the evaluations."""
    accepted = [r for r in rows if r["accepted"]]
    paths = {p: sum(r["path"] == p for r in accepted) for p in ("zero_shot", "fine_tune", "scratch")}
    trained = sorted(60 * r["minutes"] for r in accepted)
    return {
        "tracker": tracker, "motions": len(rows), "accepted": len(accepted),
        **{f"accepted_{p}": n for p, n in paths.items()},
        "wall_s": wall_s, "device_s_per_accepted": wall_s / len(accepted) if accepted else float("nan"),
        "median_training_s_of_accepted": trained[len(trained) // 2] if trained else float("nan"),
    }  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("what", choices=["throughput", "train", "ops"])
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--envs", type=int, default=4096)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--envs-per-motion", type=int, default=4096)
    parser.add_argument("--motions", type=int, default=10, help="train: at most this many of the set")
    sets = "train: the gate's clips (mocap and choreographed), the universal tracker's held-out programs, or both"
    parser.add_argument("--motions-from", choices=sorted(MOTION_SETS), default="gate", help=sets)
    starts = "train: from scratch, or from the built-in universal tracker (zero-shot, else fine-tuned)"
    parser.add_argument("--tracker", choices=["scratch", "universal"], default="scratch", help=starts)
    parser.add_argument("--workers", type=int, default=1, help="train: processes choreographing held-out programs")
    parser.add_argument("--state", type=Path, help="train: resume from and checkpoint to this file")
    parser.add_argument("--iterations", type=int, default=3000)
    parser.add_argument("--eval-interval", type=int, default=50)
    parser.add_argument("--minutes", type=float, default=8.0)
    # MuJoCo's own limits are 100 / 50.
    parser.add_argument("--solver-iterations", type=int, default=EnvConfig.solver_iterations, help="solver cap")
    parser.add_argument("--solver-ls-iterations", type=int, default=EnvConfig.solver_ls_iterations, help="line search")
    parser.add_argument("--log-dir", type=Path)
    parser.add_argument("--json", type=Path)
    parser.add_argument(
        "--cuda-graph",
        action=argparse.BooleanOptionalAction,
        default=EnvConfig.cuda_graph,
        help="train with the whole env step as one CUDA graph",
    )
    parser.add_argument(
        "--compile",
        action=argparse.BooleanOptionalAction,
        default=EnvConfig.compile,
        help="fuse the env step's arithmetic with torch.compile",
    )
    args = parser.parse_args()
    print(header(args.device), flush=True)
    result = {"throughput": throughput, "train": train, "ops": kernel_ops}[args.what](args)
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
