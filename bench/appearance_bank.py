"""Appearance bank: build time on a pool the paper's size and the coverage table (N = 10, 20, 50, all).

Without real DINOv2 features of a fine-tuning set this uses a synthetic pool with the same size and
dimension (clustered unit vectors); with --features FILE.pt (a (P, D) tensor) it uses those.

    .venv/bin/python bench/appearance_bank.py [--pool 148040] [--dim 768] [--device cuda] [--features f.pt]
"""

from __future__ import annotations

import argparse
import subprocess
import time

import torch

from pipeline.identity.bank import greedy_cover_order, report


def synthetic_pool(n: int, dim: int, looks: int, device: str) -> torch.Tensor:
    g = torch.Generator(device=device).manual_seed(0)
    centres = torch.nn.functional.normalize(torch.randn(looks, dim, device=device, generator=g), dim=-1)
    which = torch.randint(0, looks, (n,), device=device, generator=g)
    noise = torch.randn(n, dim, device=device, generator=g) * 0.008  # within a look: cosine ≈ 0.95
    return torch.nn.functional.normalize(centres[which] + noise, dim=-1)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--pool", type=int, default=148_040)
    parser.add_argument("--dim", type=int, default=768)
    parser.add_argument("--looks", type=int, default=400)
    parser.add_argument("--tau", type=float, default=0.8)
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--features")
    args = parser.parse_args()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    card = torch.cuda.get_device_name() if args.device == "cuda" else "cpu"
    features = (
        torch.load(args.features).to(args.device)
        if args.features
        else synthetic_pool(args.pool, args.dim, args.looks, args.device)
    )
    if args.device == "cuda":
        torch.cuda.synchronize()
    t0 = time.perf_counter()
    order = greedy_cover_order(features, args.tau)
    if args.device == "cuda":
        torch.cuda.synchronize()
    seconds = time.perf_counter() - t0
    print(f"{card}, torch {torch.__version__}, commit {commit}")
    print(f"pool {len(features)} × {features.shape[1]}: greedy cover of {len(order)} frames in {seconds:.1f} s")
    print(f"{'N':>6s} {'coverage':>9s} {'mean sim':>9s}")
    for n in (10, 20, 50, len(order)):
        bank = torch.nn.functional.normalize(features[order[:n]], dim=-1)
        r = report(features, bank, args.tau)
        label = "all" if n == len(order) else str(n)
        print(f"{label:>6s} {100 * r.coverage:8.1f}% {r.mean_similarity:9.3f}")


if __name__ == "__main__":
    main()
