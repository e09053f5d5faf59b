"""Liveness and readiness: the API answers and the database does too."""

from __future__ import annotations

from importlib.metadata import version

from fastapi import APIRouter
from fastapi.responses import JSONResponse
from sqlalchemy import text

from api.deps import ServicesDep
from api.schemas.responses import Health

router = APIRouter(tags=["health"])


@router.get("/health", response_model=Health, responses={503: {"model": Health}})
def health(services: ServicesDep) -> Health | JSONResponse:
    try:
        with services.db.engine.connect() as conn:
            conn.execute(text("SELECT 1"))
        database = "ok"
    except Exception as exc:
        database = f"unavailable: {type(exc).__name__}"
    body = Health(status="ok" if database == "ok" else "degraded", database=database, version=version("unimo"))
    if database != "ok":
        return JSONResponse(body.model_dump(), status_code=503)
    return body
