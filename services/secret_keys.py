"""Secrets are deployment settings only: how a key that names a credential is recognised in batch settings,
so that it is refused at submission and scrubbed from records made before that."""

from __future__ import annotations

import re
from typing import Any

SECRET_KEY = re.compile(
    r"api[_-]?key|secret|passw(or)?d|token|credential|authori[sz]ation|bearer|private[_-]?key", re.IGNORECASE
)


def is_secret_key(key: object) -> bool:
    return isinstance(key, str) and bool(SECRET_KEY.search(key))


def secret_paths(data: Any, path: str = "settings") -> list[str]:
    """Paths of keys that name credentials (``settings.stages.screening.vlm.api_key``)."""
    found = []
    if isinstance(data, dict):
        for key, value in data.items():
            here = f"{path}.{key}"
            if is_secret_key(key):
                found.append(here)
            found += secret_paths(value, here)
    elif isinstance(data, list):
        for i, value in enumerate(data):
            found += secret_paths(value, f"{path}[{i}]")
    return found


def scrubbed(data: Any) -> Any:
    """``data`` without any credential-like key (for records made before such keys were refused)."""
    if isinstance(data, dict):
        return {k: scrubbed(v) for k, v in data.items() if not is_secret_key(k)}
    if isinstance(data, list):
        return [scrubbed(v) for v in data]
    return data
