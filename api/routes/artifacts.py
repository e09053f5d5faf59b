"""Artifact download by key; keys are validated so that no request leaves the store."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, status
from fastapi.responses import StreamingResponse

from api.deps import ReadAccess, ServicesDep
from services.downloads import InvalidKey, NotFound, open_artifact

router = APIRouter(prefix="/artifacts", tags=["artifacts"], dependencies=[ReadAccess])


@router.get(
    "/{key:path}",
    name="download_artifact",
    response_class=StreamingResponse,
    responses={200: {"content": {"application/octet-stream": {}}}, 404: {"description": "No such artifact"}},
)
def download_artifact(key: str, services: ServicesDep) -> StreamingResponse:
    try:
        download = open_artifact(services.artifacts, key)
    except InvalidKey as exc:
        raise HTTPException(status.HTTP_400_BAD_REQUEST, str(exc)) from exc
    except NotFound as exc:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(exc)) from exc
    return StreamingResponse(
        download.chunks(),
        media_type=download.media_type,
        headers={
            "Content-Length": str(download.size),
            "Content-Disposition": f'attachment; filename="{download.name}"',
            "X-Content-Type-Options": "nosniff",
        },
    )
