"""API keys: random tokens shown once; the database keeps only their SHA-256 digest."""

from __future__ import annotations

import hashlib
import secrets

from sqlalchemy import select
from sqlalchemy.orm import Session

from services.models import ApiKey, utcnow

TOKEN_PREFIX = "unimo_"


def _digest(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def create_key(session: Session, name: str) -> tuple[ApiKey, str]:
    """A new key; returns the row and the token (the only time the token is visible)."""
    token = TOKEN_PREFIX + secrets.token_urlsafe(32)
    key = ApiKey(name=name, prefix=token[: len(TOKEN_PREFIX) + 6], digest=_digest(token))
    session.add(key)
    session.flush()
    return key, token


def verify(session: Session, token: str) -> ApiKey | None:
    if not token.startswith(TOKEN_PREFIX):
        return None
    key = session.scalar(select(ApiKey).where(ApiKey.digest == _digest(token)))
    if key is None or key.revoked_at is not None:
        return None
    return key


def revoke(session: Session, key_id: int) -> bool:
    key = session.get(ApiKey, key_id)
    if key is None or key.revoked_at is not None:
        return False
    key.revoked_at = utcnow()
    return True


def list_keys(session: Session) -> list[ApiKey]:
    return list(session.scalars(select(ApiKey).order_by(ApiKey.id)))
