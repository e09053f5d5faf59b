"""The dataset manifest: format information and the accepted motions' index rows, each listed as soon as it
is accepted (the index, refreshed every few seconds while motions are accepted, plus the entries since)."""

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
    rows, next_cursor = services.dataset.page(cursor, limit)
    return DatasetManifest(info=services.dataset.info(), motions=rows, next_cursor=next_cursor)
