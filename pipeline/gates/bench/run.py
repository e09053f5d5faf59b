"""One clip of the gate benchmark through every gate: filmed by the ``sim`` generator (with its defect, if it
has one), then screened, extracted and judged by the semantic, geometric, alignment and tracking pre-check
gates with a batch's settings. Every gate judges every clip it can (not only those the gates before it passed),
so that each gate's own recall is measured as well as the pipeline's."""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.alignment.decode import decode
from pipeline.alignment.gate import AlignmentSettings, alignment_gate
from pipeline.alignment.recogniser import Recogniser
from pipeline.extraction.extract import ExtractionSettings, extract
from pipeline.extraction.keypoints import KeypointDetector
from pipeline.gates.bench.corpus import CorpusClip
from pipeline.gates.decision import GateDecision
from pipeline.gates.embedders import SilhouetteEmbedder
from pipeline.gates.geometric import Plausibility, geometric_gate
from pipeline.gates.screening import BuiltinScreener, ScreeningSettings, screen_video
from pipeline.gates.semantic import semantic_gate
from pipeline.gates.thresholds import GateThresholds
from pipeline.generation.backend import SimGenerator
from pipeline.generation.choreography import ChoreographyError
from pipeline.generation.defects import DefectNotApplicable
from pipeline.generation.settings import GenerationSettings
from pipeline.generation.video_io import VideoError, read_clip
from pipeline.process_pool import map_in_processes
from pipeline.prompts.proposal import Proposal
from pipeline.robot.model import Robot, load_robot
from pipeline.tracking.feasibility import check_reference

# In pipeline order; "tracking" is the tracking stage's pre-check (no policy is trained in the benchmark).
GATES = ("generating", "screening", "extraction", "semantic_gate", "geometric_gate", "alignment_gate", "tracking")


@dataclass(frozen=True)
class BenchStages:
    """What the benchmark's clips are judged with: a resolved batch's settings for these stages (no defaults of
    its own: ``unimo gates bench`` passes a batch's, so the benchmark judges as a batch would)."""

    generating: GenerationSettings
    screening: ScreeningSettings
    extracting: ExtractionSettings
    geometric_gate: Plausibility
    alignment_gate: AlignmentSettings
    gates: GateThresholds


@dataclass
class ClipOutcome:
    index: int
    prompt: str
    defect: str | None
    family: str
    # gate → {"passed", "reason", "scores"}; a gate that could not judge is absent
    decisions: dict[str, dict[str, Any]]
    seconds: float
    skipped: str | None = None  # why the clip could not be filmed with its defect (left out of the figures)

    @property
    def first_rejection(self) -> str | None:
        """The gate that ends this clip in the pipeline (None: it reaches tracking's training)."""
        return next((g for g in GATES if g in self.decisions and not self.decisions[g]["passed"]), None)


class GateBench:
    """The models load once; ``run`` films and judges one clip."""

    def __init__(self, robot: Robot, stages: BenchStages, keypoint_model: Path, recogniser: Path):
        if stages.generating.generator != "sim":
            raise ValueError("the gate benchmark films its corpus with the sim generator")
        self.robot, self.stages = robot, stages
        self.generator = SimGenerator(robot)
        self.detector = KeypointDetector(keypoint_model, device="cpu")
        self.recogniser = Recogniser.load(recogniser)
        self.embedder = SilhouetteEmbedder()

    def run(self, clip: CorpusClip) -> ClipOutcome:
        start = time.perf_counter()
        with tempfile.TemporaryDirectory(prefix="unimo-gatebench-") as tmp:
            try:
                proposal, decisions = self._judge(clip, Path(tmp))
            except DefectNotApplicable as exc:
                return ClipOutcome(clip.index, "", clip.defect, clip.family, {}, time.perf_counter() - start, str(exc))
        return ClipOutcome(clip.index, proposal.text, clip.defect, clip.family, decisions, time.perf_counter() - start)

    def _judge(self, clip: CorpusClip, tmp: Path) -> tuple[Proposal, dict[str, dict[str, Any]]]:
        """The prompt filmed, and every gate's decision on its clip."""
        s, robot = self.stages, self.robot
        out: dict[str, dict[str, Any]] = {}

        def record(gate: str, decision: GateDecision) -> None:
            scores = {k: float(v) for k, v in decision.scores.items()}  # numpy scalars are no JSON
            out[gate] = {"passed": decision.passed, "reason": decision.reason, "scores": scores}

        camera = robot.canonical_camera.scaled(s.generating.resolution_scale)
        made = None
        for proposal in clip.candidates:
            try:
                made = self.generator.generate(proposal, None, camera, clip.seed, tmp, defect=clip.defect, strict=True)
                break
            except DefectNotApplicable:
                continue
            except ChoreographyError as exc:
                return proposal, {"generating": {"passed": False, "reason": str(exc)}}
        if made is None:
            raise DefectNotApplicable(f"clip {clip.index}: {clip.defect} applies to none of its candidate prompts")
        record("screening", screen_video(robot, made.video, made.meta_path, [BuiltinScreener(s.screening.checks)]))
        try:
            ex = s.extracting
            result = extract(robot, self.detector, made.video, made.meta, ex.fit, "cpu", ex.detect_batch)
        except (VideoError, ValueError) as exc:
            out["extraction"] = {"passed": False, "reason": str(exc)}
            return proposal, out
        fit = result.fit
        record("extraction", GateDecision(True, {}))
        frames = read_clip(made.video, made.meta)
        g = s.gates
        semantic = semantic_gate(
            robot, frames, fit.frame_states, made.meta.camera_model(), self.embedder,
            g.semantic_min_similarity, g.semantic_frame_stride,
        )  # fmt: skip
        record("semantic_gate", semantic)
        record(
            "geometric_gate",
            geometric_gate(
                fit.reprojection_px, fit.frame_states, made.meta.fps, result.keypoints, fit.confidences,
                g.reprojection_mean_max_px, g.reprojection_frame_max_px, s.geometric_gate,
            ),
        )  # fmt: skip
        recognition = decode(self.recogniser.probabilities(fit.motion))
        record("alignment_gate", alignment_gate(proposal, recognition, s.alignment_gate.judge_counts))
        record("tracking", check_reference(robot, fit.motion, g.feasibility))
        return proposal, out


def _bench(
    robot: str, stages: BenchStages, keypoint_model: Path, recogniser: Path
) -> Callable[[CorpusClip], ClipOutcome]:
    return GateBench(load_robot(robot), stages, keypoint_model, recogniser).run


def run_corpus(
    clips: list[CorpusClip],
    stages: BenchStages,
    keypoint_model: Path,
    recogniser: Path,
    workers: int = 2,
    progress: Callable[[ClipOutcome], None] | None = None,
    robot: str = "go2",
) -> list[ClipOutcome]:
    """Every clip through ``GateBench.run`` in ``workers`` processes (each loads the models once), in corpus
    order whatever order they finish in."""
    init = (robot, stages, keypoint_model, recogniser)
    outcomes: list[ClipOutcome] = []
    for outcome in map_in_processes(_bench, init, clips, workers):
        outcomes.append(outcome)
        if progress is not None:
            progress(outcome)
    return outcomes
