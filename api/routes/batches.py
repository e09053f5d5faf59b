"""Batches: submit (idempotent), list, get with per-state counts, cancel."""

from __future__ import annotations

import hashlib
import json
from typing import Annotated

from fastapi import APIRouter, Header, HTTPException, Query, Response, status
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from api.deps import IdPath, IdQuery, ReadAccess, ServicesDep, SessionDep, WriteKey, WriteSessionDep
from api.schemas.actions import BatchCreate
from api.schemas.responses import BatchOut, BatchPage
from services import batches, queries, records
from services.batch_settings import SettingsError
from services.batches import BatchRequest, NoProposer, ProposerFailed, QuotaExceeded
from services.imports import VideoImportError
from services.lifecycle import TERMINAL
from services.models import Batch, Prompt
from services.records import IdempotencyConflict

router = APIRouter(prefix="/batches", tags=["batches"])


def batch_out(session: Session, batch: Batch, counts: dict[str, int] | None = None) -> BatchOut:
    counts = counts or queries.batch_state_counts(session, [batch.id])[batch.id]
    prompts = session.scalar(select(func.count()).select_from(Prompt).where(Prompt.batch_id == batch.id)) or 0
    return BatchOut(
        id=batch.id,
        name=batch.name,
        created_at=batch.created_at,
        cancelled_at=batch.cancelled_at,
        candidates_per_prompt=batch.candidates_per_prompt,
        prompts=prompts,
        motions=sum(counts.values()),
        counts=counts,
        finished=sum(n for s, n in counts.items() if s in TERMINAL),
        settings=batch.settings,
    )


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    response_model=BatchOut,
    responses={200: {"description": "Replay of an earlier request with the same Idempotency-Key"}},
)
def submit_batch(
    body: BatchCreate,
    services: ServicesDep,
    session: WriteSessionDep,
    key: WriteKey,
    response: Response,
    idempotency_key: Annotated[
        str | None,
        Header(pattern=r"^[\x21-\x7e]{1,200}$", description="Replays of this key by the same API key return its batch"),
    ] = None,
) -> BatchOut:
    limits = services.settings
    errors = body.limit_errors(limits.max_prompts_per_batch, limits.max_prompt_chars)
    if errors:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, "; ".join(errors))
    digest = hashlib.sha256(json.dumps(body.model_dump(mode="json"), sort_keys=True).encode()).hexdigest()
    try:
        request = BatchRequest(
            body.settings, tuple(body.proposals()), body.propose, body.candidates_per_prompt, body.name,
            tuple(body.videos()),
        )  # fmt: skip
        batch, created = batches.submit(session, services, request, key.id, idempotency_key, digest)
    except (SettingsError, NoProposer, VideoImportError) as exc:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, str(exc)) from None
    except QuotaExceeded as exc:
        raise HTTPException(status.HTTP_429_TOO_MANY_REQUESTS, str(exc)) from None
    except IdempotencyConflict as exc:
        raise HTTPException(status.HTTP_409_CONFLICT, str(exc)) from None
    except ProposerFailed as exc:  # the LLM endpoint is down or talks nonsense: say so, keep nothing
        raise HTTPException(status.HTTP_502_BAD_GATEWAY, str(exc)) from None
    if not created:
        response.status_code = status.HTTP_200_OK
    session.flush()
    return batch_out(session, batch)


@router.get("", response_model=BatchPage, dependencies=[ReadAccess])
def list_batches(
    session: SessionDep, cursor: IdQuery = None, limit: Annotated[int, Query(ge=1, le=200)] = 50
) -> BatchPage:
    batches, next_cursor = queries.list_batches(session, cursor, limit)
    counts = queries.batch_state_counts(session, [b.id for b in batches])
    return BatchPage(items=[batch_out(session, b, counts[b.id]) for b in batches], next_cursor=next_cursor)


def _get(session: Session, batch_id: int) -> Batch:
    batch = session.get(Batch, batch_id)
    if batch is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"batch {batch_id} not found")
    return batch


@router.get("/{batch_id}", response_model=BatchOut, dependencies=[ReadAccess])
def get_batch(batch_id: IdPath, session: SessionDep) -> BatchOut:
    return batch_out(session, _get(session, batch_id))


@router.post("/{batch_id}/cancel", response_model=BatchOut)
def cancel_batch(batch_id: IdPath, session: WriteSessionDep, key: WriteKey) -> BatchOut:
    batch = _get(session, batch_id)
    records.cancel_batch(session, batch_id)
    session.flush()
    session.refresh(batch)
    return batch_out(session, batch)
