"""Packing and scale-out of the tracking stage: env steps per second and motions per hour with 1, 2 and 4
tracking actors sharing one GPU (Ray, fractional num_gpus), and the same on 1, 2, 4, 8 GPUs of one host
(each GPU its own actors; Ray gives each actor its GPU as cuda:0). Each actor packs several motions into
its simulator.

    .venv/bin/python bench/packing.py [--gpus 1 2 4 8] [--actors 1 2 4] [--motions-per-actor 2] [--envs 1024]
                                      [--iterations 50]

Each configuration trains the same choreographed clips for a fixed number of iterations (no early stop),
so the figures compare throughput, not convergence; each run ends with one evaluation. Scaling efficiency
is a configuration's rate over (GPUs × the one-GPU rate with as many actors per GPU). Without CUDA, the
GPUs are Ray resources only and the actors train on the CPU (a smoke run of the script).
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
        trainer = TrackingTrainer(robot, motions, EnvConfig(envs_per_motion=envs), config, device)
        t0 = time.perf_counter()
        trainer.train()
        return time.perf_counter() - t0


TEXTS = ["sit", "bow", "dance", "turn around", "wave your left paw", "nod", "hop", "stretch"]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--gpus", type=int, nargs="+", default=[1], help="GPU counts to run (those the host has)")
    parser.add_argument("--actors", type=int, nargs="+", default=[1, 2, 4], help="actors per GPU")
    parser.add_argument("--motions-per-actor", type=int, default=2)
    parser.add_argument("--envs", type=int, default=1024, help="envs per motion")
    parser.add_argument("--iterations", type=int, default=50)
    args = parser.parse_args()
    device = "cuda" if torch.cuda.is_available() else "cpu"
    host_gpus = torch.cuda.device_count() if device == "cuda" else max(args.gpus)
    repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=repo)
    card = torch.cuda.get_device_name() if device == "cuda" else "cpu"
    print(f"{host_gpus} × {card}, torch {torch.__version__}, commit {commit.stdout.strip()}")
    # The actors must see the same packages as this driver (on the GPU machine they come via PYTHONPATH).
    path = os.pathsep.join(p for p in (repo, os.environ.get("PYTHONPATH", "")) if p)
    ray.init(num_gpus=host_gpus, runtime_env={"env_vars": {"PYTHONPATH": path}})
    steps_per_iteration = 24
    one_gpu: dict[int, float] = {}  # actors per GPU → env-steps/s on one GPU
    for g in [g for g in args.gpus if g <= host_gpus]:
        for per_gpu in args.actors:
            # g × per_gpu actors of 1/per_gpu GPU each fill exactly g GPUs, per_gpu on each.
            n, m = g * per_gpu, args.motions_per_actor
            actors = [Packer.options(num_gpus=1.0 / per_gpu).remote() for _ in range(n)]
            jobs = [
                a.train.remote(TEXTS[(i * m) % len(TEXTS) :][:m], args.envs, args.iterations, device)
                for i, a in enumerate(actors)
            ]
            t0 = time.perf_counter()
            train_s = max(ray.get(jobs))
            wall = time.perf_counter() - t0
            motions = n * m
            rate = motions * args.envs * steps_per_iteration * args.iterations / train_s
            if g == 1:
                one_gpu[per_gpu] = rate
            base = one_gpu.get(per_gpu)
            scaling = f", scaling efficiency {rate / (g * base):.2f}" if g > 1 and base else ""
            print(
                f"{g} GPU(s) × {per_gpu} actor(s) × {m} motions × {args.envs} envs: {wall:.0f} s wall ({train_s:.0f} s "
                f"training, the rest start-up), {rate:,.0f} env-steps/s while training, "
                f"{3600 * motions / wall:.1f} motions/hour at {args.iterations} iterations each{scaling}",
                flush=True,
            )
            for a in actors:
                ray.kill(a)
    ray.shutdown()


if __name__ == "__main__":
    main()
