"""The one settings object of the control plane (environment variables prefixed ``UNIMO_``)."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

from workers.contract import StageResources
from workers.deployment import Deployment, Endpoint, ModelFiles, RobotSource


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="UNIMO_", env_nested_delimiter="__", extra="ignore")

    home: Path = Field(Path("runs/unimo"), description="Root folder of the embedded defaults")
    database_url: str = Field("", description="SQLAlchemy URL; empty = SQLite in {home}/unimo.db")
    artifacts_url: str = Field("", description="fsspec URL of the artifact store; empty = {home}/artifacts")
    dataset_dir: str = Field("", description="Folder of the dataset store; empty = {home}/dataset")
    ray_address: str = Field("", description="Ray cluster to join ('auto', 'ray://host:10001'); empty = local")
    ray_num_cpus: int | None = Field(None, description="CPUs of a local Ray instance (None: all)")

    # What batches may name (they never carry URLs, keys or paths): chat endpoints, model files, robots.
    # UNIMO_ENDPOINTS='{"judge": {"base_url": "http://vlm:8000/v1", "model": "qwen2-vl", "api_key": "..."}}'
    endpoints: dict[str, Endpoint] = Field(default_factory=dict)
    # UNIMO_MODELS='{"keypoints": {"gpu": "/models/keypoints.pt"}, "clip": {"vit-b16": "/models/clip"},
    #                "wan22": {"wan22": "/models/Wan2.2-I2V-A14B-Diffusers"}, "wan22_lora": {"robot": "/runs/lora"}}'
    models: ModelFiles = Field(default_factory=ModelFiles)
    # UNIMO_ROBOTS='{"go2-menagerie": {"description": "go2", "model": "/assets/unitree_go2/scene.xml"}}'
    robots: dict[str, RobotSource] = Field(default_factory=dict)

    # Prompt proposal: the built-in grammar, or an OpenAI-compatible chat endpoint named in `endpoints`.
    proposer: Literal["grammar", "openai"] = "grammar"
    proposer_endpoint: str = "llm"

    # Ray resources of each stage's tries, e.g. {"tracking": {"num_gpus": 1, "max_concurrency": 8}}.
    stage_resources: dict[str, StageResources] = Field(default_factory=dict)
    # The alignment gate in the pipeline (UNIMO_ALIGNMENT_GATE=1). Off by default: with it on, the README's first
    # command accepts nothing, since the quick tracking budget accepts only a motion the extraction flattened
    # into standing, which this gate rejects (README, "weak points"); still so with the universal tracker's start.
    alignment_gate: bool = False

    # Dispatcher.
    max_in_flight: int = 16
    max_attempts: int = 3  # tries of a stage that raise, before the motion fails
    # Tries of a stage lost with the machinery (its worker, actor or node died or restarted, its dispatcher's lease
    # ran out): they spend none of max_attempts, and a motion fails only after this many (one that kills every
    # worker it meets).
    max_lost_tries: int = 10
    retry_backoff_s: float = 2.0  # first retry delay; doubles each attempt
    retry_backoff_max_s: float = 60.0
    lease_s: float = 60.0  # a running stage run is re-dispatched if not renewed for this long
    heartbeat_s: float = 10.0
    reconcile_s: float = 15.0
    poll_s: float = 0.5

    # API.
    require_keys_for_reads: bool = False
    public_url: str = Field("", description="Origin of artifact links (https://unimo.example.org); empty: paths")
    max_prompts_per_batch: int = 10_000
    max_motions_per_batch: int = 10_000  # prompts × candidates
    max_active_motions_per_key: int = 100_000  # motions of one API key's batches not yet ended
    max_prompt_chars: int = 2_000
    max_request_bytes: int = 2_000_000
    # Videos a batch brings (POST /uploads): stored as sent; a stage decodes all its frames into memory at once.
    max_upload_bytes: int = 200_000_000
    max_upload_frames: int = 1_500

    def deployment(self) -> Deployment:
        """What stage workers are given to resolve the names a batch cites."""
        return Deployment(endpoints=self.endpoints, models=self.models, robots=self.robots)

    def resolved_database_url(self) -> str:
        return self.database_url or f"sqlite:///{self.home / 'unimo.db'}"

    def resolved_artifacts_url(self) -> str:
        return self.artifacts_url or str((self.home / "artifacts").resolve())

    def resolved_dataset_dir(self) -> Path:
        return Path(self.dataset_dir) if self.dataset_dir else self.home / "dataset"


@lru_cache
def get_settings() -> Settings:
    return Settings()
