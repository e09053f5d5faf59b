"""Artifact downloads for the API: a key is checked, the file opened and measured before any response starts.

A folder is not an artifact (404); neither is anything whose real path leaves the store (a symlink out).
"""

from __future__ import annotations

import mimetypes
import os
from collections.abc import Iterator
from dataclasses import dataclass
from typing import IO

from workers.artifacts import ArtifactError, ArtifactStore, check_key

CHUNK = 1 << 20


class InvalidKey(ValueError):
    pass


class NotFound(LookupError):
    pass


@dataclass
class Download:
    name: str
    media_type: str
    size: int
    handle: IO[bytes]

    def chunks(self) -> Iterator[bytes]:
        with self.handle:
            while block := self.handle.read(CHUNK):
                yield block


def open_artifact(store: ArtifactStore, key: str) -> Download:
    try:
        check_key(key)
    except ArtifactError as exc:
        raise InvalidKey(str(exc)) from None
    path = store.path(key)
    if store.is_local:
        root = os.path.realpath(store.root)
        real = os.path.realpath(path)
        if os.path.commonpath([root, real]) != root or not os.path.isfile(real):
            raise NotFound(f"artifact {key!r} not found")
        handle: IO[bytes] = open(real, "rb")  # noqa: SIM115 - closed by Download.chunks
        size = os.fstat(handle.fileno()).st_size
    else:
        if not store.fs.isfile(path):
            raise NotFound(f"artifact {key!r} not found")
        handle = store.fs.open(path, "rb")
        size = int(store.fs.size(path))
    media = mimetypes.guess_type(key)[0] or "application/octet-stream"
    return Download(key.rsplit("/", 1)[-1], media, size, handle)
