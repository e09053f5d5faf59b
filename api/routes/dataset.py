"""The dataset manifest: format information and the accepted motions' index rows."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query

from api.deps import IdQuery, ReadAccess, ServicesDep
from api.schemas.responses import DatasetManifest

router = APIRouter(prefix="/dataset", tags=["dataset"], dependencies=[ReadAccess])


@router.get("", response_model=DatasetManifest)
def manifest(
    services: ServicesDep, cursor: IdQuery = None, limit: Annotated[int, Query(ge=1, le=1000)] = 200
) -> DatasetManifest:
    rows = [r for r in services.dataset.rows() if cursor is None or r["motion_id"] > cursor]
    page = rows[:limit]
    more = len(rows) > limit
    return DatasetManifest(
        info=services.dataset.info(), motions=page, next_cursor=page[-1]["motion_id"] if more and page else None
    )
