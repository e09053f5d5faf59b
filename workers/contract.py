"""The contract between the dispatcher and stage workers: what a stage receives and returns.

A stage is a plain callable ``(StageContext) -> StageResult`` (a Ray task), or a class whose
instances are such callables (a Ray actor that loads its model once). Large payloads never travel
in these objects: stages read and write artifacts under ``output_prefix`` in the artifact store and
return their keys. Stages must be idempotent: a retry writes under a new attempt's prefix.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class StageContext:
    motion_id: int
    batch_id: int
    stage: str
    attempt: int
    prompt: str
    prompt_details: dict[str, Any]
    settings: dict[str, Any]  # this batch's settings for this stage (thresholds, sizes, ...)
    inputs: dict[str, str]  # artifact keys produced by earlier stages, by name
    artifacts_url: str
    output_prefix: str  # "{motion}/{stage}/{attempt}"


@dataclass
class StageResult:
    passed: bool = True
    outputs: dict[str, str] = field(default_factory=dict)  # name → artifact key
    metrics: dict[str, Any] = field(default_factory=dict)
    reason: str | None = None  # required when not passed: why the gate said no
    worker: str = ""  # filled in by the Ray shell: node, pid

    def __post_init__(self) -> None:
        if not self.passed and not self.reason:
            raise ValueError("a rejecting stage must give a reason")


StageFn = Callable[[StageContext], StageResult]


@dataclass(frozen=True)
class StageSpec:
    """How one lifecycle stage runs: the callable and the resources each try asks Ray for."""

    stage: str
    fn: StageFn | type  # a function (task) or a class of callables (actor)
    num_cpus: float = 1.0
    num_gpus: float = 0.0
    resources: dict[str, float] = field(default_factory=dict)
    actors: int = 1  # actor pool size, for class stages
    max_concurrency: int = 1  # tries one actor runs at once (several motions per GPU)

    @property
    def is_actor(self) -> bool:
        return isinstance(self.fn, type)
