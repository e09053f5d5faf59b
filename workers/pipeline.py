"""The product's pipeline: every lifecycle stage with its worker and the resources each try asks for.

Resource requests are settings (``UNIMO_STAGE_RESOURCES``, e.g. ``{"tracking": {"num_gpus": 1}}``):
on a laptop everything is CPU; on a cluster generation and tracking go to GPU workers (custom
resources such as ``{"gpu_tracking": 1}`` pin them to their worker group).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from workers import stages, tracking
from workers.contract import StageSpec

# Small CPU shares by default: actors hold theirs for life, and on a 2-core laptop six stages must fit.
DEFAULTS: tuple[StageSpec, ...] = (
    StageSpec("generating", stages.Generate, num_cpus=0.25),
    StageSpec("screening", stages.screen, num_cpus=0.25),
    StageSpec("extracting", stages.Extract, num_cpus=0.25),
    StageSpec("semantic_gate", stages.SemanticGate, num_cpus=0.25),
    StageSpec("geometric_gate", stages.geometric, num_cpus=0.1),
    StageSpec("tracking", tracking.Track, num_cpus=0.25, max_concurrency=4),
)

_FIELDS = {"num_cpus", "num_gpus", "resources", "actors", "max_concurrency"}


def default_pipeline(resources: dict[str, dict[str, Any]] | None = None) -> list[StageSpec]:
    resources = resources or {}
    unknown = set(resources) - {s.stage for s in DEFAULTS}
    if unknown:
        raise ValueError(f"resources for unknown stages {sorted(unknown)}")
    specs = []
    for spec in DEFAULTS:
        wanted = resources.get(spec.stage, {})
        bad = set(wanted) - _FIELDS
        if bad:
            raise ValueError(f"{spec.stage}: unknown resource fields {sorted(bad)}; use {sorted(_FIELDS)}")
        specs.append(replace(spec, **wanted))
    return specs
