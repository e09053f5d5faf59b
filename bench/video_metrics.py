"""The Fréchet distance of FID/FVD: time and agreement with scipy's matrix square root (printed).

.venv/bin/python bench/video_metrics.py [--dims 2048 512] [--vectors 60 5000]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import time

import numpy as np
import scipy.linalg

from pipeline.identity.video_metrics import frechet_distance, gaussian


def _with_sqrtm(a: np.ndarray, b: np.ndarray) -> float:
    """The textbook form (pytorch-fid's): a general square root of Σa Σb."""
    (mu_a, cov_a), (mu_b, cov_b) = gaussian(a), gaussian(b)
    root = np.real(scipy.linalg.sqrtm(cov_a @ cov_b))
    return float(((mu_a - mu_b) ** 2).sum() + np.trace(cov_a) + np.trace(cov_b) - 2 * np.trace(root))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--dims", type=int, nargs="+", default=[2048, 512])  # InceptionV3's, R3D-18's
    parser.add_argument("--vectors", type=int, nargs="+", default=[60, 5000])
    args = parser.parse_args()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    print(f"{os.cpu_count()} CPUs, numpy {np.__version__}, scipy {scipy.__version__}, commit {commit}")
    rng = np.random.default_rng(0)
    for dim in args.dims:
        mix = rng.normal(size=(dim, dim)) / np.sqrt(dim)
        for n in args.vectors:
            a, b = rng.normal(size=(n, dim)), rng.normal(0.1, 1.2, size=(n, dim)) @ mix
            t = time.perf_counter()
            ours = frechet_distance(a, b)
            ours_s = time.perf_counter() - t
            t = time.perf_counter()
            theirs = _with_sqrtm(a, b)
            theirs_s = time.perf_counter() - t
            print(f"{dim:5d}-D, {n:5d} vectors: ours {ours_s:6.2f} s, sqrtm {theirs_s:6.2f} s, "
                  f"relative difference {abs(ours - theirs) / abs(theirs):.1e}")  # fmt: skip


if __name__ == "__main__":
    main()
