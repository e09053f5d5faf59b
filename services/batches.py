"""Submitting a batch: resolve its settings against the deployment, take its prompts (given or proposed),
record it with its candidate motions."""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy.orm import Session

from pipeline.prompts.proposal import Proposal, ProposalError
from services import records
from services.batch_settings import BatchSettings
from services.container import Services
from services.models import Batch
from services.records import PromptIn


class ProposerFailed(RuntimeError):
    """The prompt proposer (an LLM endpoint) is down or gave nothing usable; nothing was recorded."""


class NoProposer(ValueError):
    """``propose`` was asked of a deployment without a proposer."""


@dataclass(frozen=True)
class BatchRequest:
    settings: BatchSettings
    proposals: tuple[Proposal, ...] = ()  # explicit prompts, or
    propose: int | None = None  # this many from the configured proposer
    candidates_per_prompt: int = 1
    name: str = ""


def submit(
    session: Session,
    services: Services,
    request: BatchRequest,
    submitted_by: int | None = None,
    idempotency_key: str | None = None,
) -> tuple[Batch, bool]:
    """Record the batch; (batch, created). SettingsError if its settings name what the deployment lacks."""
    settings = request.settings.resolved(services.settings.deployment())
    if request.propose is not None:
        if services.proposer is None:
            raise NoProposer("no prompt proposer is configured")
        try:
            prompts = services.proposer(request.propose, settings.seed)
        except ProposalError as exc:
            raise ProposerFailed(f"prompt proposer failed: {exc}") from exc
    else:
        prompts = [PromptIn(p.text, p.details()) for p in request.proposals]
    return records.create_batch(
        session, prompts, settings.record(), request.candidates_per_prompt, request.name, idempotency_key, submitted_by
    )
