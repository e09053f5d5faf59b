"""Submitting a batch: resolve its settings against the deployment, take its prompts (given or proposed) and the
videos any of them bring (``services.imports``), record it with its candidate motions."""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy.orm import Session

from pipeline.prompts.proposal import Proposal, ProposalError
from services import records
from services.batch_settings import BatchSettings, SettingsError
from services.container import Services
from services.imports import VideoImportError, VideoIn, imported_outputs
from services.models import Batch
from services.records import PromptIn


class ProposerFailed(RuntimeError):
    """The prompt proposer (an LLM endpoint) is down or gave nothing usable; nothing was recorded."""


class NoProposer(ValueError):
    """``propose`` was asked of a deployment without a proposer."""


class QuotaExceeded(RuntimeError):
    """The submitter has too many motions not yet ended (``max_active_motions_per_key``)."""


@dataclass(frozen=True)
class BatchRequest:
    settings: BatchSettings
    proposals: tuple[Proposal, ...] = ()  # explicit prompts, or
    propose: int | None = None  # this many from the configured proposer
    candidates_per_prompt: int = 1
    name: str = ""
    videos: tuple[VideoIn | None, ...] = ()  # beside `proposals`: the clip a prompt brings, or None

    def __post_init__(self) -> None:
        if self.videos and len(self.videos) != len(self.proposals):
            raise ValueError("videos go one per prompt (None where a prompt brings none)")
        if any(self.videos) and self.candidates_per_prompt != 1:
            raise VideoImportError("a prompt that brings its video is one candidate: candidates_per_prompt must be 1")


def submit(
    session: Session,
    services: Services,
    request: BatchRequest,
    submitted_by: int | None = None,
    idempotency_key: str | None = None,
    request_digest: str | None = None,
) -> tuple[Batch, bool]:
    """Record the batch; (batch, created). SettingsError if its settings name what the deployment lacks,
    SettingsError or QuotaExceeded if it would make more motions than the deployment allows, VideoImportError if a
    video it brings cannot be taken (``submitted_by`` may name its own uploads; None: this machine's caller)."""
    if idempotency_key is not None:  # a replay returns its batch before anything else is asked of anyone
        existing = records.replayed_batch(session, submitted_by, idempotency_key, request_digest)
        if existing is not None:
            return existing, False
    limits = services.settings
    settings = request.settings.resolved(limits.deployment())
    prompts_wanted = request.propose if request.propose is not None else len(request.proposals)
    motions = prompts_wanted * request.candidates_per_prompt
    if motions > limits.max_motions_per_batch:
        raise SettingsError(
            f"a batch makes at most {limits.max_motions_per_batch} motions (prompts × candidates), this one {motions}"
        )
    if submitted_by is not None:
        active = records.active_motions_of(session, submitted_by)
        if active + motions > limits.max_active_motions_per_key:
            raise QuotaExceeded(
                f"this API key has {active} motions not yet ended and may have at most "
                f"{limits.max_active_motions_per_key}: wait for them, or cancel a batch"
            )
    if request.propose is not None:
        if services.proposer is None:
            raise NoProposer("no prompt proposer is configured")
        try:
            prompts = services.proposer(request.propose, settings.seed)
        except ProposalError as exc:
            raise ProposerFailed(f"prompt proposer failed: {exc}") from exc
    else:
        prompts = [PromptIn(p.text, p.details()) for p in request.proposals]
        for prompt, video in zip(prompts, request.videos, strict=False):
            if video is not None:  # what generation would have made, checked and written before anything is recorded
                outputs = imported_outputs(
                    services.artifacts, limits.deployment(), video, submitted_by, settings.robot, prompt.text,
                    limits.max_upload_frames,
                )  # fmt: skip
                prompt.details["imported"] = outputs
    return records.create_batch(
        session, prompts, settings.record(), request.candidates_per_prompt, request.name, idempotency_key,
        submitted_by, request_digest,
    )  # fmt: skip
