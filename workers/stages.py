"""The pipeline's stage workers: thin shells around pipeline/ that read and write artifacts.

Each receives its stage's typed settings (parsed once by the dispatcher) and returns a StageResult whose
metrics are the stage's scores and whose reason says, for a rejection, what failed. A broken input
(unreadable video, missing artifact) is a rejection with the reason; an unexpected error is raised, so
that the dispatcher retries the try and finally fails only this motion.
"""

from __future__ import annotations

import functools
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

import pipeline  # noqa: F401  (picks the GL backend before mujoco loads)
from pipeline.alignment.decode import decode
from pipeline.alignment.gate import AlignmentSettings, alignment_gate
from pipeline.alignment.recogniser import Recogniser, RecogniserError
from pipeline.devices import resolve_device
from pipeline.extraction.extract import Detection, Extraction, ExtractionSettings, detect_many, fit_detections
from pipeline.extraction.fit_file import FitFileError, FitRecord, load_fit, save_fit
from pipeline.gates.geometric import geometric_gate
from pipeline.gates.screening import (
    BuiltinScreener,
    Screener,
    ScreeningSettings,
    VLMJudgeSettings,
    load_clip,
    screen_video,
)
from pipeline.gates.semantic import SemanticSettings, semantic_gate
from pipeline.generation.backend import SimGenerator
from pipeline.generation.choreography import ChoreographyError
from pipeline.generation.settings import GenerationSettings
from pipeline.generation.video_io import VideoError, VideoMeta, read_clip
from pipeline.motion.formats.native import read_native, write_native
from pipeline.motion.motion import MotionError
from workers.artifacts import ArtifactError
from workers.contract import Artifact, StageContext, StageResult
from workers.packing import Packer
from workers.stage_io import StageIO


class Generate:
    """Prompt → video through the batch's generator: ``sim`` (default) or ``wan22``; one model per actor,
    loaded once."""

    def __init__(self) -> None:
        self.generators: dict[tuple, Any] = {}

    def _generator(self, ctx: StageContext, robot):
        s: GenerationSettings = ctx.settings
        key = (s.generator, ctx.robot, s.wan)
        if key not in self.generators:
            if s.generator == "sim":
                self.generators[key] = SimGenerator(robot)
            else:
                from pipeline.generation.wan import WanGenerator

                d = ctx.deployment
                lora = d.wan_lora(s.wan.lora) if s.wan.lora else None
                self.generators[key] = WanGenerator(robot, s.wan, d.wan_model(s.wan.model), lora)
        return self.generators[key]

    def __call__(self, ctx: StageContext) -> StageResult:
        s: GenerationSettings = ctx.settings
        with StageIO(ctx) as io_:
            robot = io_.robot
            generator = self._generator(ctx, robot)
            seed = ctx.seed * 1_000_003 + ctx.motion_id
            camera = robot.canonical_camera.scaled(s.resolution_scale)  # quick runs film at half size
            defect = {"defect": s.defects.pick(np.random.default_rng([seed, 1]))} if s.defects.rates else {}
            try:
                made = generator.generate(ctx.proposal, None, camera, seed, io_.scratch / "out", **defect)
            except ChoreographyError as exc:
                return StageResult(passed=False, reason=f"the sim generator cannot play this prompt: {exc}")
            io_.publish(Artifact.VIDEO, made.video)
            io_.publish(Artifact.VIDEO_META, made.meta_path)
            io_.publish(Artifact.REFERENCE, made.video.parent / "reference.png")
            if made.truth is not None:
                io_.publish(Artifact.TRUTH, made.truth)
            return StageResult(
                outputs=io_.outputs,
                metrics={"frames": made.meta.num_frames, "seconds": made.meta.num_frames / made.meta.fps},
            )


def _vlm_judge(ctx: StageContext, settings: VLMJudgeSettings, criteria: tuple[str, ...] | None = None):
    from pipeline.chat import ChatClient
    from pipeline.gates.vlm_judge import CRITERIA, VLMJudge

    endpoint = ctx.deployment.endpoint(settings.endpoint)
    client = ChatClient(endpoint.base_url, endpoint.model, endpoint.api_key, endpoint.timeout_s)
    return VLMJudge(client, frames=settings.frames, min_score=settings.min_score, criteria=criteria or CRITERIA)


def screen(ctx: StageContext) -> StageResult:
    s: ScreeningSettings = ctx.settings
    screeners: list[Screener] = [BuiltinScreener(s.checks)]
    if s.vlm is not None:
        screeners.append(_vlm_judge(ctx, s.vlm))
    with StageIO(ctx) as io_:
        try:
            video, meta = io_.fetch(Artifact.VIDEO), io_.fetch(Artifact.VIDEO_META)
        except ArtifactError as exc:
            return StageResult(passed=False, reason=str(exc))
        decision = screen_video(io_.robot, video, meta, screeners)
        return StageResult(passed=decision.passed, metrics=decision.scores, reason=decision.reason or None)


@dataclass
class _Clip:
    ctx: StageContext
    io: StageIO
    video: Path
    meta: VideoMeta


class Extract:
    """Video → Motion at 50 Hz + per-frame reprojection error; the keypoint model loads once per actor. Clips
    that arrive together are fitted in one problem (``ExtractionSettings.pack``; on a GPU by default)."""

    def __init__(self) -> None:
        self.detectors: dict[tuple[str, str], Any] = {}
        self.packer: Packer[_Clip, StageResult] = Packer(self._extract)

    def _detector(self, ctx: StageContext, device: str):
        from pipeline.extraction.keypoints import KeypointDetector

        key = (ctx.settings.model, device)
        if key not in self.detectors:
            self.detectors[key] = KeypointDetector(ctx.deployment.keypoint_model(ctx.settings.model), device=device)
        return self.detectors[key]

    def __call__(self, ctx: StageContext) -> StageResult:
        s: ExtractionSettings = ctx.settings
        device = resolve_device(s.device)
        with StageIO(ctx) as io_:
            try:
                video, meta_path = io_.fetch(Artifact.VIDEO), io_.fetch(Artifact.VIDEO_META)
                meta = VideoMeta.read(meta_path)
            except (ArtifactError, VideoError) as exc:
                return StageResult(passed=False, reason=str(exc))
            key = (s, device, ctx.robot, json.dumps(meta.camera, sort_keys=True))  # a pack: one fit, one camera
            return self.packer.submit(_Clip(ctx, io_, video, meta), key, s.pack_size(device), s.pack_wait_s)

    def _extract(self, clips: list[_Clip]) -> list[StageResult | BaseException]:
        """A pack of clips: read, detected together (``detect_many``: every clip's frames in memory at once), then
        fitted together. A clip that cannot be read is rejected alone, and an error is only its own clip's."""
        s: ExtractionSettings = clips[0].ctx.settings
        device = resolve_device(s.device)
        robot = clips[0].io.robot
        detector = self._detector(clips[0].ctx, device)
        results: dict[int, StageResult | BaseException] = {}
        read: dict[int, tuple[np.ndarray, VideoMeta, float]] = {}
        for i, clip in enumerate(clips):
            started = time.perf_counter()
            try:
                read[i] = (read_clip(clip.video, clip.meta), clip.meta, time.perf_counter() - started)
            except VideoError as exc:
                results[i] = StageResult(passed=False, reason=str(exc))
            except Exception as exc:  # this clip's try fails (and is retried); the others go on
                results[i] = exc
        detections = _together_else_alone(
            read,
            lambda pack: detect_many(
                robot, detector, [(f, m) for f, m, _ in pack], s.detect_batch, [r for *_, r in pack]
            ),
        )
        results.update({i: d for i, d in detections.items() if isinstance(d, BaseException)})
        fitted = _together_else_alone(
            {i: d for i, d in detections.items() if isinstance(d, Detection)},
            lambda found: fit_detections(robot, found, s.fit, device),
        )
        ok = sum(not isinstance(f, BaseException) for f in fitted.values())
        for i, extraction in fitted.items():
            try:
                if isinstance(extraction, BaseException):
                    raise extraction
                results[i] = self._publish(clips[i], extraction, ok, device)
            except Exception as exc:
                results[i] = exc
        return [results[i] for i in range(len(clips))]

    @staticmethod
    def _publish(clip: _Clip, extraction: Extraction, packed: int, device: str) -> StageResult:
        io_ = clip.io
        motion_path = io_.out("motion.npz")
        write_native(
            extraction.fit.motion.with_meta(prompt=clip.ctx.proposal.text), motion_path, io_.robot.description.joints
        )
        fit_path = io_.out("fit.npz")
        save_fit(FitRecord.of(extraction), fit_path)
        io_.publish(Artifact.MOTION, motion_path)
        io_.publish(Artifact.FIT, fit_path)
        return StageResult(outputs=io_.outputs, metrics={**extraction.fit.stats, "device": device, "packed": packed})


Item = TypeVar("Item")
Done = TypeVar("Done")


def _together_else_alone(
    items: dict[int, Item], run: Callable[[list[Item]], list[Done]]
) -> dict[int, Done | BaseException]:
    """``run`` on all the items at once (a pack); where that fails, on each alone (the same result), so that an error
    is one item's."""
    if not items:
        return {}
    try:
        return dict(zip(items, run(list(items.values())), strict=True))
    except Exception as exc:
        if len(items) == 1:
            return {i: exc for i in items}
    done: dict[int, Done | BaseException] = {}
    for i, item in items.items():
        try:
            done[i] = run([item])[0]
        except Exception as exc:
            done[i] = exc
    return done


class SemanticGate:
    """Re-render the fitted trajectory under the clip's camera and compare embeddings."""

    def __init__(self) -> None:
        self.embedders: dict[tuple[str, str], Any] = {}

    def _embedder(self, ctx: StageContext):
        from pipeline.gates.embedders import ClipEmbedder, SilhouetteEmbedder

        s: SemanticSettings = ctx.settings
        device = resolve_device(s.device)
        key = (s.embedder, device)
        if key not in self.embedders:
            self.embedders[key] = (
                SilhouetteEmbedder() if s.builtin else ClipEmbedder(ctx.deployment.clip_model(s.embedder), device)
            )
        return self.embedders[key]

    def __call__(self, ctx: StageContext) -> StageResult:
        gates = ctx.gates
        with StageIO(ctx) as io_:
            try:
                meta = VideoMeta.read(io_.fetch(Artifact.VIDEO_META))
                frames = read_clip(io_.fetch(Artifact.VIDEO), meta)
                fit = load_fit(io_.fetch(Artifact.FIT))
            except (ArtifactError, VideoError, FitFileError) as exc:
                return StageResult(passed=False, reason=str(exc))
            decision = semantic_gate(
                io_.robot,
                frames,
                fit.frame_states,
                meta.camera_model(),
                self._embedder(ctx),
                threshold=gates.semantic_min_similarity,
                stride=gates.semantic_frame_stride,
            )
        return StageResult(passed=decision.passed, metrics=decision.scores, reason=decision.reason or None)


def geometric(ctx: StageContext) -> StageResult:
    gates = ctx.gates
    with StageIO(ctx) as io_:
        try:
            fit = load_fit(io_.fetch(Artifact.FIT))
        except (ArtifactError, FitFileError) as exc:
            return StageResult(passed=False, reason=str(exc))
        decision = geometric_gate(
            fit.reprojection_px,
            fit.frame_states,
            fit.fps,
            fit.keypoints,
            fit.confidences,
            gates.reprojection_mean_max_px,
            gates.reprojection_frame_max_px,
            ctx.settings,
        )
    return StageResult(passed=decision.passed, metrics=decision.scores, reason=decision.reason or None)


@functools.lru_cache(maxsize=4)
def _recogniser(path: Path) -> Recogniser:
    return Recogniser.load(path)  # small and quick to load; kept per worker process


def align(ctx: StageContext) -> StageResult:
    """Does the extracted motion show what the prompt asked? The recogniser reads the motion (or, with
    ``vlm``, a VLM judges the clip's frames); the metrics say what was recognised, in words."""
    s: AlignmentSettings = ctx.settings
    with StageIO(ctx) as io_:
        try:
            if s.vlm is not None:
                clip = load_clip(io_.robot, io_.fetch(Artifact.VIDEO), io_.fetch(Artifact.VIDEO_META))
                decision = _vlm_judge(ctx, s.vlm, ("prompt_alignment",)).screen(clip)
                return StageResult(passed=decision.passed, metrics=decision.scores, reason=decision.reason or None)
            motion = read_native(io_.fetch(Artifact.MOTION))
        except (ArtifactError, VideoError, MotionError) as exc:
            return StageResult(passed=False, reason=str(exc))
        recogniser = _recogniser(ctx.deployment.recogniser_model(s.recogniser))
        if recogniser.robot != io_.robot.description.name:
            raise RecogniserError(
                f"the recogniser {s.recogniser!r} reads {recogniser.robot} motions, not {io_.robot.description.name}"
            )
        recognition = decode(recogniser.probabilities(motion))
        decision = alignment_gate(ctx.proposal, recognition, s.judge_counts)
        metrics = {
            **decision.scores,
            "recognised": recognition.summary(),
            "recognised_description": recognition.description(),
        }
    return StageResult(passed=decision.passed, metrics=metrics, reason=decision.reason or None)
