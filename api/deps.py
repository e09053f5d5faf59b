"""Injected dependencies: the services container, a database session, the caller's API key."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, Header, HTTPException, Path, Query, Request, status
from sqlalchemy.orm import Session

from services import apikeys
from services.container import Services
from services.models import ApiKey


def get_services(request: Request) -> Services:
    return request.app.state.services


ServicesDep = Annotated[Services, Depends(get_services)]


def get_session(services: ServicesDep) -> Iterator[Session]:
    with services.db.session() as session:
        yield session


SessionDep = Annotated[Session, Depends(get_session)]


def get_write_session(services: ServicesDep) -> Iterator[Session]:
    with services.db.session(write=True) as session:
        yield session


# Writes verify the key and write in one transaction that holds the write lock from its start (SQLite).
WriteSessionDep = Annotated[Session, Depends(get_write_session)]


def _token(authorization: str | None, x_api_key: str | None) -> str | None:
    if x_api_key:
        return x_api_key.strip()
    if authorization and authorization.lower().startswith("bearer "):
        return authorization[7:].strip()
    return None


def _check(session: Session, token: str | None) -> ApiKey:
    key = apikeys.verify(session, token) if token else None
    if key is None:
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            "a valid API key is required (Authorization: Bearer …)",
            headers={"WWW-Authenticate": "Bearer"},
        )
    return key


def require_key(
    session: WriteSessionDep,
    authorization: Annotated[str | None, Header()] = None,
    x_api_key: Annotated[str | None, Header()] = None,
) -> ApiKey:
    return _check(session, _token(authorization, x_api_key))


def read_access(
    services: ServicesDep,
    session: SessionDep,
    authorization: Annotated[str | None, Header()] = None,
    x_api_key: Annotated[str | None, Header()] = None,
) -> ApiKey | None:
    if not services.settings.require_keys_for_reads:
        return None
    return _check(session, _token(authorization, x_api_key))


def require_key_id(
    services: ServicesDep,
    authorization: Annotated[str | None, Header()] = None,
    x_api_key: Annotated[str | None, Header()] = None,
) -> int:
    """The caller's key, checked in a session of its own that ends at once: for a long request (an upload)
    that must hold no transaction while it reads its body."""
    with services.db.session() as session:
        return _check(session, _token(authorization, x_api_key)).id


WriteKey = Annotated[ApiKey, Depends(require_key)]
WriteKeyId = Annotated[int, Depends(require_key_id)]
ReadAccess = Depends(read_access)

# Database ids are signed 64-bit integers; anything else is a 422, never an overflow deep in the driver.
MAX_ID = 2**63 - 1
IdPath = Annotated[int, Path(ge=1, le=MAX_ID)]
IdQuery = Annotated[int | None, Query(ge=0, le=MAX_ID)]
