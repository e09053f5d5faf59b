"""The contract between the dispatcher and stage workers: what a stage receives, needs, makes and returns.

A stage is a plain callable ``(StageContext) -> StageResult`` (a Ray task), or a class whose instances are
such callables (a Ray actor that loads its model once). Its ``StageSpec`` declares its typed settings, the
artifacts it needs from earlier stages and those it makes; the dispatcher checks at start that every need
is made upstream, parses the batch's settings for the stage once into that type, and hands the stage only
what it needs. Large payloads never travel in these objects: stages read and write artifacts under
``output_prefix`` in the artifact store and return their keys. Stages must be idempotent: a retry writes
under a new attempt's prefix.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from enum import StrEnum
from typing import Any

from pydantic import ConfigDict

from pipeline.gates.thresholds import GateThresholds
from pipeline.prompts.proposal import Proposal
from workers.deployment import Deployment


class Artifact(StrEnum):
    """The names stages publish their outputs under (and declare in ``needs`` / ``makes``)."""

    VIDEO = "video"  # mp4
    VIDEO_META = "video_meta"  # video.json: camera, fps, frames, prompt (pipeline.generation.video_io.VideoMeta)
    REFERENCE = "reference"  # png: the image the clip starts from
    TRUTH = "truth"  # npz: the trajectory filmed, when the generator knows it (sim)
    MOTION = "motion"  # npz: the extracted motion at 50 Hz (pipeline.motion.formats.native)
    FIT = "fit"  # fit.npz (pipeline.extraction.fit_file)
    POLICY_ONNX = "policy_onnx"  # the tracking policy, self-contained ONNX
    POLICY_JSON = "policy_json"  # its observation layout, action scale, default pose and gains
    POLICY_CHECKPOINT = "policy_checkpoint"  # rsl-rl checkpoint (model.pt)


@dataclass(frozen=True)
class NoSettings:
    """For a stage that takes no settings."""

    __pydantic_config__ = ConfigDict(extra="forbid")


@dataclass(frozen=True)
class StageContext:
    motion_id: int
    batch_id: int
    stage: str
    attempt: int
    proposal: Proposal  # the prompt as written: text, generation prompt, description, instruction
    settings: Any  # this stage's settings, already parsed into the type its StageSpec declares
    inputs: Mapping[str, str]  # artifact keys of what this stage needs, by name
    artifacts_url: str
    output_prefix: str  # "{motion}/{stage}/{attempt}"
    makes: frozenset[str] = frozenset()  # the names this stage may publish
    candidate: int = 0
    robot: str = "go2"  # the batch's robot, by name (Deployment.robot)
    seed: int = 0
    gates: GateThresholds = field(default_factory=GateThresholds)
    deployment: Deployment = field(default_factory=Deployment)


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
        self.metrics = finite_metrics(self.metrics)
        if self.reason is not None:
            self.reason = storable_text(self.reason)


def storable_text(text: str) -> str:
    """Text every database stores: no NUL (PostgreSQL refuses it), no lone surrogates (not UTF-8)."""
    return text.replace("\x00", "").encode("utf-8", "replace").decode("utf-8")


def finite_metrics(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """Metrics as plain JSON: numpy scalars become numbers; NaN and ±inf (which PostgreSQL's json refuses)
    become null and are listed under ``nonfinite``, so a reader can tell "unknown" from "absent"."""
    nonfinite: list[str] = []

    def plain(value: Any, path: str) -> Any:
        if isinstance(value, Mapping):
            return {str(k): plain(v, f"{path}{k}.") for k, v in value.items()}
        if isinstance(value, list | tuple):
            return [plain(v, f"{path}{i}.") for i, v in enumerate(value)]
        if isinstance(value, str):
            return storable_text(value)
        if isinstance(value, bool) or value is None:
            return value
        if hasattr(value, "item"):  # numpy / torch scalar
            value = value.item()
        if isinstance(value, float) and not math.isfinite(value):
            nonfinite.append(path.rstrip("."))
            return None
        if isinstance(value, int | float):
            return value
        raise TypeError(f"metric {path.rstrip('.')!r} is a {type(value).__name__}, not a number or text")

    out = {str(k): plain(v, f"{k}.") for k, v in metrics.items() if k != "nonfinite"}
    if nonfinite:
        out["nonfinite"] = sorted(nonfinite)
    return out


StageFn = Callable[[StageContext], StageResult]


@dataclass(frozen=True)
class StageSpec:
    """How one lifecycle stage runs: the callable, its settings type, what it needs and makes, and the
    resources each try asks Ray for."""

    stage: str
    fn: StageFn | type  # a function (task) or a class of callables (actor)
    settings: type = NoSettings  # a frozen dataclass (or pydantic model) with extra="forbid"
    needs: frozenset[str] = frozenset()
    makes: frozenset[str] = frozenset()
    num_cpus: float = 1.0
    num_gpus: float = 0.0
    resources: dict[str, float] = field(default_factory=dict)
    actors: int = 1  # actor pool size, for class stages
    max_concurrency: int = 1  # tries one actor runs at once (several motions per GPU)
    # A try that has run this long fails and is stopped; its wait for a worker or an actor slot does not count.
    max_duration_s: float = 3600.0

    @property
    def is_actor(self) -> bool:
        return isinstance(self.fn, type)


@dataclass(frozen=True)
class StageResources:
    """What a deployment asks Ray for per try of one stage; unset fields keep the spec's own."""

    __pydantic_config__ = ConfigDict(extra="forbid")

    num_cpus: float | None = None
    num_gpus: float | None = None
    resources: dict[str, float] | None = None  # custom resources pin a stage to a worker group
    actors: int | None = None
    max_concurrency: int | None = None
    max_duration_s: float | None = None

    def overrides(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) is not None}


class ContractError(ValueError):
    """A list of stage specs that cannot run: a need nobody upstream makes."""


def check_contracts(specs: Sequence[StageSpec], final_needs: frozenset[str] = frozenset()) -> None:
    """Every stage's needs are made by an earlier stage; ``final_needs`` (what the acceptor takes into the
    dataset) by some stage."""
    made: set[str] = set()
    for spec in specs:
        missing = sorted(spec.needs - made)
        if missing:
            raise ContractError(f"stage {spec.stage} needs {missing}, which no earlier stage makes")
        made |= spec.makes
    missing = sorted(final_needs - made)
    if missing:
        raise ContractError(f"the dataset needs {missing}, which no stage makes")
