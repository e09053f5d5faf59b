"""Artifact download by key; keys are validated so that no request leaves the store."""

from __future__ import annotations

import mimetypes

from fastapi import APIRouter, HTTPException, status
from fastapi.responses import StreamingResponse

from api.deps import ReadAccess, ServicesDep
from workers.artifacts import ArtifactError, check_key

router = APIRouter(prefix="/artifacts", tags=["artifacts"], dependencies=[ReadAccess])


@router.get(
    "/{key:path}",
    name="download_artifact",
    response_class=StreamingResponse,
    responses={200: {"content": {"application/octet-stream": {}}}, 404: {"description": "No such artifact"}},
)
def download_artifact(key: str, services: ServicesDep) -> StreamingResponse:
    try:
        check_key(key)
    except ArtifactError as exc:
        raise HTTPException(status.HTTP_400_BAD_REQUEST, str(exc)) from exc
    store = services.artifacts
    if not store.exists(key):
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"artifact {key!r} not found")
    media = mimetypes.guess_type(key)[0] or "application/octet-stream"

    def chunks():
        with store.open(key) as fh:
            while block := fh.read(1 << 20):
                yield block

    name = key.rsplit("/", 1)[-1]
    return StreamingResponse(
        chunks(),
        media_type=media,
        headers={"Content-Length": str(store.size(key)), "Content-Disposition": f'inline; filename="{name}"'},
    )
