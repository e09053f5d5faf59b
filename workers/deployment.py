"""What a deployment names for batches to cite: chat endpoints, model files and robots.

A batch refers to each of these by name only. URLs, keys and paths live in the deployment's settings
(``UNIMO_ENDPOINTS``, ``UNIMO_MODELS``, ``UNIMO_ROBOTS``), never in a batch, a record or a response, so a client
can neither point a worker at an address of its choice nor make it open a file of its choice.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar

from pydantic import ConfigDict

from pipeline.alignment.weights import DEFAULT_RECOGNISER
from pipeline.extraction.weights import DEFAULT_CHECKPOINT

T = TypeVar("T")
BUILTIN_MODEL = "default"  # our own weights of each kind, in the repo
BUILTIN_ROBOT = "go2"


class UnknownName(LookupError):
    """A batch names an endpoint, model or robot the deployment does not configure."""

    def __init__(self, kind: str, name: str, known: list[str], setting: str):
        super().__init__(f"no {kind} named {name!r} is configured ({setting}); known: {known or 'none'}")


@dataclass(frozen=True)
class Endpoint:
    """An OpenAI-compatible chat endpoint (vLLM, Ollama, Gemini's compatible API)."""

    __pydantic_config__ = ConfigDict(extra="forbid")

    base_url: str
    model: str
    api_key: str = field(default="", repr=False)
    timeout_s: float = 60.0


@dataclass(frozen=True)
class RobotSource:
    """A robot: a description (built-in name or YAML path) and optionally the MJCF/URDF it describes."""

    __pydantic_config__ = ConfigDict(extra="forbid")

    description: str
    model: str | None = None


@dataclass(frozen=True)
class ModelFiles:
    """Local weights by name, per kind."""

    __pydantic_config__ = ConfigDict(extra="forbid")

    keypoints: Mapping[str, str] = field(default_factory=dict)  # checkpoints of `unimo keypoints train`
    recognisers: Mapping[str, str] = field(default_factory=dict)  # checkpoints of `unimo alignment train`
    clip: Mapping[str, str] = field(default_factory=dict)  # CLIP image towers (transformers layout)
    wan22: Mapping[str, str] = field(default_factory=dict)  # Wan2.2-I2V-A14B (diffusers layout)
    wan22_lora: Mapping[str, str] = field(default_factory=dict)  # LoRAs of `unimo finetune wan22`


@dataclass(frozen=True)
class Deployment:
    __pydantic_config__ = ConfigDict(extra="forbid")

    endpoints: Mapping[str, Endpoint] = field(default_factory=dict)
    models: ModelFiles = field(default_factory=ModelFiles)
    robots: Mapping[str, RobotSource] = field(default_factory=dict)

    def endpoint(self, name: str) -> Endpoint:
        return _look_up(self.endpoints, name, "chat endpoint", "UNIMO_ENDPOINTS")

    def keypoint_model(self, name: str) -> Path:
        known = {BUILTIN_MODEL: str(DEFAULT_CHECKPOINT), **self.models.keypoints}
        return Path(_look_up(known, name, "keypoint model", "UNIMO_MODELS.keypoints"))

    def recogniser_model(self, name: str) -> Path:
        known = {BUILTIN_MODEL: str(DEFAULT_RECOGNISER), **self.models.recognisers}
        return Path(_look_up(known, name, "behaviour recogniser", "UNIMO_MODELS.recognisers"))

    def clip_model(self, name: str) -> Path:
        return Path(_look_up(self.models.clip, name, "CLIP model", "UNIMO_MODELS.clip"))

    def wan_model(self, name: str) -> Path:
        return Path(_look_up(self.models.wan22, name, "Wan2.2 model", "UNIMO_MODELS.wan22"))

    def wan_lora(self, name: str) -> Path:
        return Path(_look_up(self.models.wan22_lora, name, "Wan2.2 LoRA", "UNIMO_MODELS.wan22_lora"))

    def robot(self, name: str) -> RobotSource:
        known = {BUILTIN_ROBOT: RobotSource(BUILTIN_ROBOT), **self.robots}
        return _look_up(known, name, "robot", "UNIMO_ROBOTS")


def _look_up(table: Mapping[str, T], name: str, kind: str, setting: str) -> T:
    if name not in table:
        raise UnknownName(kind, name, sorted(table), setting)
    return table[name]
