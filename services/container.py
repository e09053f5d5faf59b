"""The control plane's parts, built once from the settings and shared by the API, CLI and dispatcher."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from services.artifacts import ArtifactStore
from services.dataset import DatasetStore
from services.db import Database
from services.records import PromptIn
from services.settings import Settings

# (count, seed) → prompts; the built-in grammar proposer or an LLM endpoint.
Proposer = Callable[[int, int], list[PromptIn]]


@dataclass
class Services:
    settings: Settings
    db: Database
    artifacts: ArtifactStore
    dataset: DatasetStore
    proposer: Proposer | None = None


def build_services(settings: Settings, proposer: Proposer | None = None) -> Services:
    settings.home.mkdir(parents=True, exist_ok=True)
    return Services(
        settings=settings,
        db=Database(settings.resolved_database_url()),
        artifacts=ArtifactStore(settings.resolved_artifacts_url()),
        dataset=DatasetStore(settings.resolved_dataset_dir()),
        proposer=proposer,
    )
