"""Motions: filtered, cursor-paginated listing and one motion with its stage runs and artifacts."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, HTTPException, Query, Request, status

from api.deps import IdPath, IdQuery, ReadAccess, SessionDep
from api.schemas.responses import MotionDetail, MotionOut, MotionPage, StageRunOut
from services import queries
from services.lifecycle import MotionState, RunState
from services.models import Motion

router = APIRouter(prefix="/motions", tags=["motions"], dependencies=[ReadAccess])


def artifact_link(request: Request, key: str) -> str:
    """The download link of an artifact: a path, or an absolute URL under the configured ``public_url`` —
    never built from the request's Host header, which a client chooses."""
    path = request.app.url_path_for("download_artifact", key=key)
    return request.app.state.services.settings.public_url.rstrip("/") + path


def motion_out(m: Motion, request: Request) -> MotionOut:
    videos = [r.outputs["video"] for r in m.runs if r.state == RunState.SUCCEEDED and "video" in (r.outputs or {})]
    video = artifact_link(request, videos[-1]) if videos else None
    return MotionOut(
        id=m.id,
        batch_id=m.batch_id,
        prompt=m.prompt.text,
        candidate=m.candidate,
        state=m.state,
        end_stage=m.end_stage,
        reason=m.reason,
        updated_at=m.updated_at,
        video=video,
    )


@router.get("", response_model=MotionPage)
def list_motions(
    session: SessionDep,
    request: Request,
    batch_id: IdQuery = None,
    state: MotionState | None = None,
    stage: MotionState | None = None,
    cursor: IdQuery = None,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
) -> MotionPage:
    page = queries.list_motions(session, batch_id, state, stage, cursor, limit)
    return MotionPage(items=[motion_out(m, request) for m in page.items], next_cursor=page.next_cursor)


@router.get("/{motion_id}", response_model=MotionDetail)
def get_motion(motion_id: IdPath, session: SessionDep, request: Request) -> MotionDetail:
    motion = queries.get_motion(session, motion_id)
    if motion is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"motion {motion_id} not found")
    runs = [
        StageRunOut(
            stage=r.stage,
            attempt=r.attempt,
            state=r.state,
            worker=r.worker,
            started_at=r.started_at,
            finished_at=r.finished_at,
            lease_expires_at=r.lease_expires_at,
            metrics=r.metrics or {},
            reason=r.reason,
            error=r.error,
            artifacts={name: artifact_link(request, key) for name, key in (r.outputs or {}).items()},
        )
        for r in motion.runs
    ]
    return MotionDetail(
        **motion_out(motion, request).model_dump(), prompt_details=motion.prompt.details or {}, runs=runs
    )
