"""Uploads: a video a batch will bring instead of generating one (``services.imports``)."""

from __future__ import annotations

import tempfile
from pathlib import Path

from fastapi import APIRouter, HTTPException, Request, status
from starlette.concurrency import run_in_threadpool

from api.deps import ServicesDep, WriteKeyId
from api.schemas.responses import UploadOut
from services.imports import VideoImportError, store_upload

PATH = "/uploads"
router = APIRouter(prefix=PATH, tags=["uploads"])


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    response_model=UploadOut,
    openapi_extra={"requestBody": {"required": True, "description": "The mp4's bytes, as they are (any Content-Type)",
                                   "content": {"application/octet-stream": {"schema": {"type": "string",
                                                                                        "format": "binary"}}}}},
)  # fmt: skip
async def upload_video(request: Request, services: ServicesDep, key_id: WriteKeyId) -> UploadOut:
    """Store an mp4 (the request body, as sent) for a batch's prompt to name as its `video`. The clip is decoded
    whole here, so a broken file is refused now, not in a stage; the same bytes uploaded again give the same key."""
    limit = services.settings.max_upload_bytes
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "upload.mp4"
        size = 0
        with path.open("wb") as fh:
            async for chunk in request.stream():
                size += len(chunk)
                if size > limit:
                    raise HTTPException(status.HTTP_413_CONTENT_TOO_LARGE, f"request body over {limit} bytes")
                fh.write(chunk)
        if not size:
            raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, "the request body is empty: send the mp4")
        try:
            upload = await run_in_threadpool(  # decoding is slow: not on the event loop
                store_upload, services.artifacts, key_id, path, services.settings.max_upload_frames
            )
        except VideoImportError as exc:
            raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, str(exc)) from None
    p = upload.probe
    return UploadOut(key=upload.key, bytes=upload.bytes, sha256=upload.sha256, width=p.width, height=p.height,
                     fps=p.fps, frames=p.num_frames)  # fmt: skip
