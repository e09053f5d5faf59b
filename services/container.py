"""The control plane's parts, built once from the settings and shared by the API, CLI and dispatcher."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from pipeline.prompts.base import PromptProposer
from pipeline.prompts.grammar import GrammarProposer
from pipeline.prompts.openai_compat import OpenAICompatProposer
from services.dataset import DatasetStore
from services.db import Database
from services.dispatcher import DispatcherStatus
from services.records import PromptIn
from services.settings import Settings
from workers.artifacts import ArtifactStore

# (count, seed) → prompts; the built-in grammar proposer or an LLM endpoint.
Proposer = Callable[[int, int], list[PromptIn]]


@dataclass
class Services:
    settings: Settings
    db: Database
    artifacts: ArtifactStore
    dataset: DatasetStore
    proposer: Proposer | None = None
    # The dispatcher working in this process (`unimo serve`), for /health: Dispatcher.status.
    dispatcher_status: Callable[[], DispatcherStatus] | None = None


def proposer_backend(settings: Settings) -> PromptProposer:
    """The configured prompt proposer: the built-in grammar, or the LLM behind ``proposer_endpoint``."""
    if settings.proposer == "openai":
        e = settings.deployment().endpoint(settings.proposer_endpoint)
        return OpenAICompatProposer(e.base_url, e.model, e.api_key, timeout_s=e.timeout_s)
    return GrammarProposer()


def make_proposer(settings: Settings) -> Proposer:
    """The configured prompt proposer, adapted to what the record stores."""
    backend = proposer_backend(settings)

    def propose(n: int, seed: int) -> list[PromptIn]:
        return [PromptIn(p.text, p.details()) for p in backend.propose(n, seed)]

    return propose


def build_services(settings: Settings) -> Services:
    settings.home.mkdir(parents=True, exist_ok=True)
    return Services(
        settings=settings,
        db=Database(settings.resolved_database_url()),
        artifacts=ArtifactStore(settings.resolved_artifacts_url()),
        dataset=DatasetStore(settings.resolved_dataset_dir()),
        proposer=make_proposer(settings),
    )
