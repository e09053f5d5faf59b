"""Forward kinematics on every available device: agreement with MuJoCo and throughput (printed).

.venv/bin/python bench/fk.py [--batch 65536]
"""

from __future__ import annotations

import argparse
import platform
import subprocess
import time

import numpy as np
import torch

import pipeline  # noqa: F401
from pipeline.robot.kinematics import ForwardKinematics, mujoco_body_poses
from pipeline.robot.model import load_robot
from pipeline.robot.sampling import random_states


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--batch", type=int, default=65536)
    args = parser.parse_args()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    gpu = torch.cuda.get_device_name() if torch.cuda.is_available() else "none"
    print(f"machine: {platform.node()}, GPU: {gpu}, torch {torch.__version__}, commit {commit}")
    robot = load_robot("go2")
    states = random_states(robot, 1000, seed=1)
    ref, _ = mujoco_body_poses(robot, states)
    devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
    for device in devices:
        for dtype in (torch.float64, torch.float32):
            fk = ForwardKinematics(robot, dtype=dtype, device=device)
            pos = fk(torch.as_tensor(states, device=device)).pos.double().cpu().numpy()
            big = torch.as_tensor(random_states(robot, args.batch, seed=2), device=device, dtype=dtype)
            fk.landmarks(big)
            if device == "cuda":
                torch.cuda.synchronize()
            t0 = time.perf_counter()
            for _ in range(10):
                fk.landmarks(big)
            if device == "cuda":
                torch.cuda.synchronize()
            rate = 10 * args.batch / (time.perf_counter() - t0)
            print(
                f"{device} {str(dtype).removeprefix('torch.')}: max |FK − mj_kinematics| over 1,000 configurations "
                f"{np.abs(pos - ref).max():.2e} m; landmarks of {args.batch:,} states: {rate:,.0f} states/s"
            )


if __name__ == "__main__":
    main()
