"""Rendering figures (printed): seconds for a 240-frame 832×480 clip end to end, and render fps.

.venv/bin/python bench/render.py [--frames 240] [--look mesh|primitive]
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import tempfile
import time
from pathlib import Path

import pipeline  # noqa: F401 - picks the offscreen GL backend before mujoco loads
from pipeline.generation.backend import SimGenerator
from pipeline.generation.choreography import Choreographer
from pipeline.generation.render import SceneRenderer
from pipeline.generation.video_io import write_mp4
from pipeline.motion.resample import resample
from pipeline.prompts.proposal import parse_prompt
from pipeline.robot.description import APPEARANCES
from pipeline.robot.model import load_robot

PROMPT = "dance twice, then spin around to the left"  # ≈ 10 s: 240 frames at 24 fps


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--frames", type=int, default=240)
    parser.add_argument("--look", choices=APPEARANCES, default=None, help="the Go2's look (default: its description's)")
    args = parser.parse_args()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    print(f"machine: {platform.node()} ({os.cpu_count()} CPUs), MUJOCO_GL={os.environ['MUJOCO_GL']}, commit {commit}")
    robot = load_robot("go2", appearance=args.look)
    print(f"look: {robot.description.appearance}")
    t0 = time.perf_counter()
    motion = Choreographer(robot)(parse_prompt(PROMPT), seed=0).motion
    t_chor = time.perf_counter() - t0
    shown = resample(motion, 24.0)
    states = shown.states[: args.frames]
    print(f"choreography of {motion.duration:.1f} s ({motion.num_frames} states at 50 Hz): {t_chor:.2f} s")
    for antialias in (False, True):
        with SceneRenderer(robot, antialias=antialias) as renderer:
            renderer.render(states[0])
            t0 = time.perf_counter()
            frames = [renderer.render(s) for s in states]
            t_render = time.perf_counter() - t0
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            write_mp4(frames, Path(tmp) / "v.mp4", 24.0)
            t_encode = time.perf_counter() - t0
        label = "4× MSAA" if antialias else "no MSAA (default)"
        print(
            f"{len(states)} frames 832×480, {label}: render {t_render:.2f} s ({len(states) / t_render:.1f} fps), "
            f"encode H.264 {t_encode:.2f} s"
        )
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        out = SimGenerator(robot).generate(parse_prompt(PROMPT), None, robot.canonical_camera, 0, Path(tmp))
        total = time.perf_counter() - t0
    print(
        f"end to end `sim` generate ({out.meta.num_frames} frames: choreograph, render, encode while rendering, "
        f"metadata, truth, reference): {total:.2f} s"
    )


if __name__ == "__main__":
    main()
