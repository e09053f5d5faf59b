"""The pipeline's stage workers: thin shells around pipeline/ that read and write artifacts.

Each returns a StageResult whose metrics are the stage's scores and whose reason says, for a rejection,
what failed. A broken input (unreadable video, missing artifact) is a rejection with the reason; an
unexpected error is raised, so that the dispatcher retries the try and finally fails only this motion.
"""

from __future__ import annotations

from dataclasses import fields, replace
from typing import Any

import numpy as np

import pipeline  # noqa: F401  (picks the GL backend before mujoco loads)
from pipeline.gates.geometric import geometric_gate
from pipeline.gates.screening import BuiltinScreener, ScreenSettings, screen_video
from pipeline.gates.semantic import semantic_gate
from pipeline.generation.backend import SimGenerator
from pipeline.generation.choreography import ChoreographyError
from pipeline.generation.video_io import VideoError, VideoMeta, read_clip
from pipeline.motion.formats.native import write_native
from pipeline.prompts.proposal import Proposal, ProposalError
from pipeline.robot.camera import Camera
from workers.artifacts import ArtifactError
from workers.contract import StageContext, StageResult
from workers.stage_io import StageIO


def _camera(robot, settings: dict[str, Any]) -> Camera:
    """The canonical camera, optionally at a lower resolution (same view) for quick runs."""
    camera = robot.canonical_camera
    scale = float(settings.get("resolution_scale", 1.0))
    if scale != 1.0:
        w, h = int(camera.width * scale) // 2 * 2, int(camera.height * scale) // 2 * 2
        camera = replace(camera, width=w, height=h)
    return camera


def _gates(ctx: StageContext) -> dict[str, Any]:
    return ctx.settings.get("gates", {})


class Generate:
    """Prompt → video through the batch's generator: ``sim`` (default) or ``wan22`` (settings ``generator:
    wan22`` and ``wan: {weights, lora, ...}``, any ``WanSettings`` field); one model per actor, loaded once."""

    def __init__(self) -> None:
        self.generators: dict[tuple, Any] = {}

    def _generator(self, robot, settings: dict[str, Any]):
        name = settings.get("generator", "sim")
        if name not in ("sim", "wan22"):
            raise ValueError(f"unknown generator {name!r}: use sim or wan22")
        key: tuple = (name, robot.description.name)
        if name == "wan22":
            from pipeline.generation.wan import WanGenerator, WanSettings

            wan = WanSettings(**settings.get("wan", {}))
            key += (wan,)
        if key not in self.generators:
            self.generators[key] = SimGenerator(robot) if name == "sim" else WanGenerator(robot, wan)
        return self.generators[key]

    def __call__(self, ctx: StageContext) -> StageResult:
        with StageIO(ctx) as io_:
            robot = io_.robot
            generator = self._generator(robot, ctx.settings)
            try:
                proposal = Proposal.from_details(ctx.prompt, ctx.prompt_details)
            except ProposalError as exc:
                return StageResult(
                    passed=False, reason=f"the {generator.name} generator cannot play this prompt: {exc}"
                )
            seed = int(ctx.settings.get("seed", 0)) * 1_000_003 + ctx.motion_id
            try:
                made = generator.generate(proposal, None, _camera(robot, ctx.settings), seed, io_.scratch / "out")
            except ChoreographyError as exc:
                return StageResult(passed=False, reason=f"the sim generator cannot play this prompt: {exc}")
            io_.publish("video", made.video)
            io_.publish("video_meta", made.meta_path)
            io_.publish("reference", made.video.parent / "reference.png")
            if made.truth is not None:
                io_.publish("truth", made.truth)
            return StageResult(
                outputs=io_.outputs,
                metrics={"frames": made.meta.num_frames, "seconds": made.meta.num_frames / made.meta.fps},
            )


def screen(ctx: StageContext) -> StageResult:
    with StageIO(ctx) as io_:
        try:
            video, meta = io_.fetch("video"), io_.fetch("video_meta")
        except ArtifactError as exc:
            return StageResult(passed=False, reason=str(exc))
        # The batch may tune the built-in checks: any ScreenSettings field in this stage's settings.
        names = {f.name for f in fields(ScreenSettings)}
        screeners = [BuiltinScreener(ScreenSettings(**{k: v for k, v in ctx.settings.items() if k in names}))]
        vlm = ctx.settings.get("vlm")
        if vlm:
            from pipeline.chat import ChatClient
            from pipeline.gates.vlm_judge import VLMJudge

            client = ChatClient(vlm["base_url"], vlm["model"], vlm.get("api_key", ""))
            screeners.append(VLMJudge(client, min_score=float(vlm.get("min_score", 6.0))))
        decision = screen_video(io_.robot, video, meta, screeners)
        return StageResult(passed=decision.passed, metrics=decision.scores, reason=decision.reason or None)


class Extract:
    """Video → Motion at 50 Hz + per-frame reprojection error; the keypoint model loads once per actor."""

    def __init__(self) -> None:
        self.detectors: dict[tuple[str, str], Any] = {}

    def _detector(self, checkpoint: str, device: str):
        from pipeline.extraction.keypoints import DEFAULT_CHECKPOINT, KeypointDetector

        key = (checkpoint or str(DEFAULT_CHECKPOINT), device)
        if key not in self.detectors:
            self.detectors[key] = KeypointDetector(key[0], device=device)
        return self.detectors[key]

    def __call__(self, ctx: StageContext) -> StageResult:
        import torch

        from pipeline.extraction.extract import extract
        from pipeline.extraction.fitting import FitSettings

        s = ctx.settings
        device = s.get("device", "cuda" if torch.cuda.is_available() else "cpu")
        fit = FitSettings(
            iterations=int(s.get("fit_iterations", FitSettings.iterations)),
            contact_iterations=int(s.get("contact_iterations", FitSettings.contact_iterations)),
            device=device,
        )
        with StageIO(ctx) as io_:
            try:
                video, meta_path = io_.fetch("video"), io_.fetch("video_meta")
                result = extract(
                    io_.robot, self._detector(s.get("checkpoint", ""), device), video, VideoMeta.read(meta_path), fit
                )
            except (ArtifactError, VideoError) as exc:
                return StageResult(passed=False, reason=str(exc))
            motion_path = io_.out("motion.npz")
            write_native(result.fit.motion.with_meta(prompt=ctx.prompt), motion_path, io_.robot.description.joints)
            fit_path = io_.out("fit.npz")
            np.savez_compressed(
                fit_path,
                frame_states=result.fit.frame_states,
                reprojection_px=result.fit.reprojection_px,
                confidences=result.fit.confidences,
                keypoints=np.asarray(result.keypoints),
                contact=result.fit.contact,
                fps=result.meta.fps,
            )
            io_.publish("motion", motion_path)
            io_.publish("fit", fit_path)
            return StageResult(outputs=io_.outputs, metrics={k: float(v) for k, v in result.fit.stats.items()})


def _fit(io_: StageIO) -> dict[str, np.ndarray]:
    with np.load(io_.fetch("fit")) as data:
        return {k: data[k] for k in data.files}


class SemanticGate:
    """Re-render the fitted trajectory under the clip's camera and compare embeddings."""

    def __init__(self) -> None:
        self.embedders: dict[str, Any] = {}

    def _embedder(self, clip_weights: str | None):
        from pipeline.gates.embedders import ClipEmbedder, SilhouetteEmbedder

        key = clip_weights or "silhouette"
        if key not in self.embedders:
            self.embedders[key] = ClipEmbedder(clip_weights) if clip_weights else SilhouetteEmbedder()
        return self.embedders[key]

    def __call__(self, ctx: StageContext) -> StageResult:
        gates = _gates(ctx)
        with StageIO(ctx) as io_:
            try:
                meta = VideoMeta.read(io_.fetch("video_meta"))
                frames = read_clip(io_.fetch("video"), meta)
                fit = _fit(io_)
            except (ArtifactError, VideoError) as exc:
                return StageResult(passed=False, reason=str(exc))
            decision = semantic_gate(
                io_.robot,
                frames,
                fit["frame_states"],
                meta.camera_model(),
                self._embedder(ctx.settings.get("clip_weights")),
                threshold=gates.get("semantic_min_similarity"),
                stride=int(gates.get("semantic_frame_stride", 4)),
            )
        return StageResult(passed=decision.passed, metrics=decision.scores, reason=decision.reason or None)


def geometric(ctx: StageContext) -> StageResult:
    gates = _gates(ctx)
    with StageIO(ctx) as io_:
        try:
            fit = _fit(io_)
        except ArtifactError as exc:
            return StageResult(passed=False, reason=str(exc))
        decision = geometric_gate(
            fit["reprojection_px"],
            fit["frame_states"],
            float(fit["fps"]),
            float(gates.get("reprojection_mean_max_px", 20.0)),
            float(gates.get("reprojection_frame_max_px", 100.0)),
        )
    metrics = {k: (v if np.isfinite(v) else None) for k, v in decision.scores.items()}  # JSON has no inf
    return StageResult(passed=decision.passed, metrics=metrics, reason=decision.reason or None)
