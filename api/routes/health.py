"""Liveness and readiness: the API answers, the database does too, and the dispatcher of this process works."""

from __future__ import annotations

from importlib.metadata import version

from fastapi import APIRouter
from fastapi.responses import JSONResponse
from sqlalchemy import text

from api.deps import ServicesDep
from api.schemas.responses import BacklogOut, DispatcherHealth, Health
from services import records

router = APIRouter(tags=["health"])


@router.get("/health", response_model=Health, responses={503: {"model": Health}})
def health(services: ServicesDep) -> Health | JSONResponse:
    backlog = None
    try:
        with services.db.session() as session:
            session.execute(text("SELECT 1"))
            backlog = BacklogOut.model_validate(records.backlog(session), from_attributes=True)
        database = "ok"
    except Exception as exc:
        database = f"unavailable: {type(exc).__name__}"
    dispatcher = None
    if services.dispatcher_status is not None:
        dispatcher = DispatcherHealth.model_validate(services.dispatcher_status(), from_attributes=True)
    healthy = database == "ok" and (dispatcher is None or dispatcher.alive)
    body = Health(
        status="ok" if healthy else "degraded", database=database, version=version("unimo"),
        dispatcher=dispatcher, backlog=backlog,
    )  # fmt: skip
    if not healthy:
        return JSONResponse(body.model_dump(), status_code=503)
    return body
