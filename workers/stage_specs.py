"""The product's stage specs: every lifecycle stage with its worker, its settings type, what it needs and
makes, and the resources each try asks for.

Resource requests are settings (``UNIMO_STAGE_RESOURCES``, e.g. ``{"tracking": {"num_gpus": 1}}``):
on a laptop everything is CPU; on a cluster generation and tracking go to GPU workers (custom
resources such as ``{"gpu_tracking": 1}`` pin them to their worker group).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace

from pipeline.alignment.gate import AlignmentSettings
from pipeline.extraction.extract import GPU_PACK, ExtractionSettings
from pipeline.gates.geometric import Plausibility
from pipeline.gates.screening import ScreeningSettings
from pipeline.gates.semantic import SemanticSettings
from pipeline.generation.settings import GenerationSettings
from pipeline.tracking.config import TrackingSettings
from workers import stages, tracking
from workers.contract import Artifact as A
from workers.contract import StageResources, StageSpec

# Small CPU shares by default: actors hold theirs for life, and on a 2-core laptop seven stages must fit.
PRODUCT_STAGES: tuple[StageSpec, ...] = (
    StageSpec(
        "generating", stages.Generate, GenerationSettings,
        makes=frozenset({A.VIDEO, A.VIDEO_META, A.REFERENCE, A.TRUTH}), num_cpus=0.25,
    ),
    StageSpec("screening", stages.screen, ScreeningSettings, needs=frozenset({A.VIDEO, A.VIDEO_META}), num_cpus=0.25),
    StageSpec(
        "extracting", stages.Extract, ExtractionSettings,
        needs=frozenset({A.VIDEO, A.VIDEO_META}), makes=frozenset({A.MOTION, A.FIT}), num_cpus=0.25,
        max_concurrency=GPU_PACK,  # enough tries in the actor to fill a pack; its packer runs one pack at a time
    ),
    StageSpec(
        "semantic_gate", stages.SemanticGate, SemanticSettings,
        needs=frozenset({A.VIDEO, A.VIDEO_META, A.FIT}), num_cpus=0.25,
    ),
    StageSpec("geometric_gate", stages.geometric, Plausibility, needs=frozenset({A.FIT}), num_cpus=0.1),
    StageSpec(
        "alignment_gate", stages.align, AlignmentSettings,
        needs=frozenset({A.MOTION, A.VIDEO, A.VIDEO_META}), num_cpus=0.1,
    ),
    StageSpec(
        "tracking", tracking.Track, TrackingSettings, needs=frozenset({A.MOTION}),
        makes=frozenset({A.POLICY_ONNX, A.POLICY_JSON, A.POLICY_CHECKPOINT}), num_cpus=0.25, max_concurrency=4,
        max_duration_s=6 * 3600.0,  # a pack of motions at the paper's budget
    ),
)  # fmt: skip


def product_stages(
    resources: Mapping[str, StageResources] | None = None, alignment_gate: bool = False
) -> list[StageSpec]:
    """The product's stages with the deployment's resource requests; the alignment gate only when asked for."""
    resources = resources or {}
    unknown = set(resources) - {s.stage for s in PRODUCT_STAGES}
    if unknown:
        raise ValueError(f"resources for unknown stages {sorted(unknown)}")
    return [
        replace(spec, **resources[spec.stage].overrides()) if spec.stage in resources else spec
        for spec in PRODUCT_STAGES
        if alignment_gate or spec.stage != "alignment_gate"
    ]
