"""Packing on one GPU: env steps per second and motions per hour with 1, 2 and 4 tracking actors sharing
the device (Ray, fractional num_gpus), each packing several motions into its simulator.

    .venv/bin/python bench/packing.py [--actors 1 2 4] [--motions-per-actor 2] [--envs 1024] [--iterations 50]

Each configuration trains the same choreographed clips for a fixed number of iterations (no early stop),
so the figures compare throughput, not convergence; each run ends with one evaluation.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import time

import ray
import torch


@ray.remote
class Packer:
    def train(self, texts: list[str], envs: int, iterations: int, device: str) -> float:
        import pipeline  # noqa: F401
        from pipeline.generation.choreography import Choreographer
        from pipeline.prompts.proposal import parse_prompt
        from pipeline.robot.model import load_robot
        from pipeline.tracking.config import EnvConfig, TrainConfig
        from pipeline.tracking.trainer import TrackingTrainer

        robot = load_robot("go2")
        motions = [Choreographer(robot)(parse_prompt(t), seed=0).motion for t in texts]
        config = TrainConfig(max_iterations=iterations, eval_interval=10**9, success_streak=10**9)
        trainer = TrackingTrainer(robot, motions, EnvConfig(num_envs=envs * len(motions)), config, device)
        t0 = time.perf_counter()
        trainer.train()
        return time.perf_counter() - t0


TEXTS = ["sit", "bow", "dance", "turn around", "wave your left paw", "nod", "hop", "stretch"]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--actors", type=int, nargs="+", default=[1, 2, 4])
    parser.add_argument("--motions-per-actor", type=int, default=2)
    parser.add_argument("--envs", type=int, default=1024, help="envs per motion")
    parser.add_argument("--iterations", type=int, default=50)
    args = parser.parse_args()
    device = "cuda" if torch.cuda.is_available() else "cpu"
    repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=repo)
    card = torch.cuda.get_device_name() if device == "cuda" else "cpu"
    print(f"{card}, torch {torch.__version__}, commit {commit.stdout.strip()}")
    # The actors must see the same packages as this driver (on the GPU machine they come via PYTHONPATH).
    path = os.pathsep.join(p for p in (repo, os.environ.get("PYTHONPATH", "")) if p)
    ray.init(num_gpus=1 if device == "cuda" else 0, runtime_env={"env_vars": {"PYTHONPATH": path}})
    steps_per_iteration = 24
    for n in args.actors:
        share = 1.0 / n if device == "cuda" else 0
        actors = [Packer.options(num_gpus=share).remote() for _ in range(n)]
        m = args.motions_per_actor
        jobs = [
            a.train.remote(TEXTS[(i * m) % len(TEXTS) :][:m], args.envs, args.iterations, device)
            for i, a in enumerate(actors)
        ]
        t0 = time.perf_counter()
        train_s = max(ray.get(jobs))
        wall = time.perf_counter() - t0
        motions = n * m
        env_steps = motions * args.envs * steps_per_iteration * args.iterations
        print(
            f"{n} actor(s) × {m} motions × {args.envs} envs: {wall:.0f} s wall ({train_s:.0f} s training, the rest "
            f"start-up), {env_steps / train_s:,.0f} env-steps/s while training, "
            f"{3600 * motions / wall:.1f} motions/hour at {args.iterations} iterations each"
        )
        for a in actors:
            ray.kill(a)
    ray.shutdown()


if __name__ == "__main__":
    main()
