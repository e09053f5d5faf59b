"""Small test stages that implement the worker contract (test doubles for the real pipeline stages)."""

from __future__ import annotations

import io
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import ConfigDict

from pipeline.motion import Motion
from pipeline.motion.formats.native import write_native
from workers.artifacts import ArtifactStore
from workers.contract import Artifact, StageContext, StageResult, StageSpec

STAND = np.array([0, 0, 0.27, 1, 0, 0, 0, *[0.0, 0.9, -1.8] * 4])


@dataclass(frozen=True)
class Knobs:
    """The test stages' settings: how long a try takes, which prompts fail or kill their worker. Stand-ins for
    the product's stages, they ignore the product's settings of the stage they stand in for (a batch submitted
    through the API records those)."""

    __pydantic_config__ = ConfigDict(extra="ignore")

    sleep: float = 0.0
    always_fail: tuple[str, ...] = ()
    kill_first_attempt: tuple[str, ...] = ()
    heartbeat_dir: str = ""  # while it sleeps, a try touches {dir}/{stage}-{motion}-{attempt} every 0.1 s
    until_file: str = ""  # a heartbeating try stops sleeping once this file exists


def _sleep(ctx: StageContext) -> None:
    """Sleep as the knobs say, leaving a heartbeat file that shows the try is still running."""
    s: Knobs = ctx.settings
    if not s.heartbeat_dir:
        time.sleep(s.sleep)
        return
    beat = Path(s.heartbeat_dir) / f"{ctx.stage}-{ctx.motion_id}-{ctx.attempt}"
    end = time.monotonic() + s.sleep
    while time.monotonic() < end and not (s.until_file and Path(s.until_file).exists()):
        beat.touch()
        time.sleep(0.1)


def make(ctx: StageContext) -> StageResult:
    """Writes a tiny motion; may sleep, fail on chosen prompts, or die on its first attempt."""
    s: Knobs = ctx.settings
    prompt = ctx.proposal.text
    _sleep(ctx)
    if prompt in s.always_fail:
        raise RuntimeError(f"cannot make {prompt!r}")
    if prompt in s.kill_first_attempt and ctx.attempt == 1:
        os._exit(1)  # the worker process dies mid-task
    store = ArtifactStore(ctx.artifacts_url)
    key = f"{ctx.output_prefix}/motion.npz"
    states = np.tile(STAND, (10, 1))
    states[:, 0] = np.linspace(0, 0.01 * ctx.motion_id, 10)
    buffer = io.BytesIO()
    write_native(Motion(states, 50.0, name=f"m{ctx.motion_id}", meta={"prompt": prompt}), buffer)
    store.put_bytes(key, buffer.getvalue())
    return StageResult(outputs={"motion": key}, metrics={"frames": 10})


def check(ctx: StageContext) -> StageResult:
    """A gate: rejects prompts containing 'reject', passes others with a score."""
    store = ArtifactStore(ctx.artifacts_url)
    if not store.exists(ctx.inputs[Artifact.MOTION]):
        raise FileNotFoundError(ctx.inputs[Artifact.MOTION])
    _sleep(ctx)
    if "reject" in ctx.proposal.text:
        return StageResult(passed=False, metrics={"score": 0.1}, reason="score 0.10 < 0.85")
    return StageResult(metrics={"score": 0.9})


class Track:
    """An actor stage: 'loads a model' once, then counts the tries it served."""

    def __init__(self) -> None:
        self.loaded_at = time.time()
        self.served = 0

    def __call__(self, ctx: StageContext) -> StageResult:
        self.served += 1
        _sleep(ctx)
        store = ArtifactStore(ctx.artifacts_url)
        key = f"{ctx.output_prefix}/report.json"
        store.put_bytes(key, json.dumps({"served": self.served}).encode())
        return StageResult(outputs={"report": key}, metrics={"success": True, "served_by_actor": self.served})


MOTION, REPORT = frozenset({Artifact.MOTION}), frozenset({"report"})


def stage_specs(actors: int = 1) -> list[StageSpec]:
    """The three test stages (`unimo serve --pipeline tests.services.stages:stage_specs`)."""
    return [
        StageSpec("generating", make, Knobs, makes=MOTION, num_cpus=0.5),
        StageSpec("extracting", check, Knobs, needs=MOTION, num_cpus=0.5),
        StageSpec("tracking", Track, Knobs, needs=MOTION, makes=REPORT, num_cpus=0.5, actors=actors),
    ]


def corrupt_video(ctx: StageContext) -> StageResult:
    """A generator whose video arrives broken (a cut-off upload): only its first bytes are there."""
    from pipeline.generation.video_io import VideoMeta
    from pipeline.robot.model import load_robot

    camera = load_robot("go2").canonical_camera
    meta = VideoMeta(
        24.0, camera.width, camera.height, 48, camera.to_dict(), 0, {"text": ctx.proposal.text}, "sim", "go2"
    )
    store = ArtifactStore(ctx.artifacts_url)
    video = store.put_bytes(f"{ctx.output_prefix}/video.mp4", b"\x00\x00\x00\x18ftypisom")
    meta_key = store.put_bytes(f"{ctx.output_prefix}/video.json", json.dumps(meta.__dict__).encode())
    return StageResult(outputs={"video": video, "video_meta": meta_key})


def echo(ctx: StageContext) -> StageResult:
    """Reports what it was given: the prompt's texts, the names of its inputs, the batch's robot and seed."""
    p = ctx.proposal
    texts = {"text": p.text, "generation_prompt": p.generation_prompt, "description": p.description}
    return StageResult(
        metrics={
            **texts,
            "instruction": p.instruction,
            "inputs": sorted(ctx.inputs),
            "robot": ctx.robot,
            "seed": ctx.seed,
        }
    )


def odd_metrics(ctx: StageContext) -> StageResult:
    """A gate whose scores a database would refuse as they are: inf and NaN, NUL and a lone surrogate."""
    return StageResult(
        metrics={"reprojection_max_px": float("inf"), "score": float("nan"), "ok": 1.5, "note": "a\x00b\ud800c"},
        reason="passed with odd numbers \x00",
    )
