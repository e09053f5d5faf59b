"""The video-model fine-tuning set: N choreographed motions × V camera views, rendered in MuJoCo.

Written as the layout DiffSynth-Studio and similar trainers read: ``videos/*.mp4`` plus
``metadata.csv`` with ``video,prompt`` columns (the structured generation prompt), and beside each
video its ``.json`` metadata and ``.truth.npz`` trajectory. Views orbit the canonical camera's
target: azimuth spread over ±75°, elevation and distance jittered.
"""

from __future__ import annotations

import csv
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

from pipeline.generation.backend import SimGenerator, prompt_record
from pipeline.generation.render import SceneRenderer
from pipeline.generation.video_io import VideoMeta, write_mp4
from pipeline.motion.formats.native import write_native
from pipeline.motion.resample import resample
from pipeline.prompts.proposal import Proposal
from pipeline.robot.camera import Camera
from pipeline.robot.model import Robot


def orbit_views(robot: Robot, views: int, seed: int = 0) -> list[Camera]:
    """`views` cameras around the canonical target; view 0 is the canonical camera itself."""
    spec = robot.description.camera
    rng = np.random.default_rng(seed)
    cameras = [robot.canonical_camera]
    offsets = np.linspace(-75, 75, max(views - 1, 1)) if views > 1 else []
    for offset in offsets[: views - 1]:
        view = replace(
            spec,
            azimuth=spec.azimuth + float(offset) + float(rng.uniform(-5, 5)),
            elevation=float(np.clip(spec.elevation + rng.uniform(-10, 8), -40, -5)),
            distance=spec.distance * float(rng.uniform(0.9, 1.2)),
        )
        cameras.append(Camera.from_spec(view))
    return cameras


def export_finetune_set(
    robot: Robot,
    proposals: list[Proposal],
    views: int,
    out_dir: Path,
    seed: int = 0,
    fps: float = 24.0,
    progress: Callable[[int, int], None] | None = None,
    max_seconds: float | None = None,
    motions: int | None = None,
) -> Path:
    """The first ``motions`` proposals (default: all) whose choreography lasts at most ``max_seconds`` (the
    training window: a longer clip would be left out of fine-tuning), each from every view."""
    out_dir = Path(out_dir)
    (out_dir / "videos").mkdir(parents=True, exist_ok=True)
    generator = SimGenerator(robot, fps=fps)
    cameras = orbit_views(robot, views, seed)
    rows = []
    wanted = len(proposals) if motions is None else motions
    total, done, kept = wanted * len(cameras), 0, 0
    for i, proposal in enumerate(proposals):
        if kept == wanted:
            break
        motion = resample(generator.choreographer(proposal, seed=seed + i).motion, fps)
        if max_seconds is not None and motion.duration > max_seconds:
            continue
        kept += 1
        for v, camera in enumerate(cameras):
            name = f"{i:05d}_view{v:02d}"
            with SceneRenderer(robot, camera, antialias=True) as renderer:
                count = write_mp4(renderer.frames(motion.states), out_dir / "videos" / f"{name}.mp4", fps)
            VideoMeta.filmed(
                camera,
                fps,
                count,
                seed=seed + i,
                prompt=prompt_record(proposal),
                generator="sim",
                robot=robot.description.name,
                extra={"view": v, "motion_index": i},
            ).write(out_dir / "videos" / f"{name}.json")
            write_native(motion, out_dir / "videos" / f"{name}.truth.npz", robot.description.joints)
            rows.append({"video": f"videos/{name}.mp4", "prompt": proposal.generation_prompt})
            done += 1
            if progress is not None:
                progress(done, total)
    if kept < wanted:
        raise ValueError(f"only {kept} of the proposals fit {max_seconds} s; propose more")
    with (out_dir / "metadata.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=["video", "prompt"])
        writer.writeheader()
        writer.writerows(rows)
    return out_dir / "metadata.csv"
