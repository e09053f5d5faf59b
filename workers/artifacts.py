"""Artifact store behind one interface (fsspec): a local folder by default, any fsspec URL otherwise.

Keys are relative POSIX paths such as ``m00000042/generating/1/video.mp4``; every try of a stage
writes under its own ``{motion}/{stage}/{attempt}/`` prefix, so a retry never touches an earlier
result. Keys are validated so that no request can reach outside the store.
"""

from __future__ import annotations

import posixpath
import re

import fsspec

_KEY = re.compile(r"^[A-Za-z0-9._\-]+(/[A-Za-z0-9._\-]+)*$")


class ArtifactError(ValueError):
    pass


def motion_key(motion_id: int) -> str:
    return f"m{motion_id:08d}"


def run_prefix(motion_id: int, stage: str, attempt: int) -> str:
    return f"{motion_key(motion_id)}/{stage}/{attempt}"


def check_key(key: str) -> str:
    if not _KEY.match(key) or any(part in (".", "..") for part in key.split("/")):
        raise ArtifactError(f"invalid artifact key {key!r}")
    return key


class ArtifactStore:
    def __init__(self, url: str):
        self.url = url.rstrip("/")
        self.fs, self.root = fsspec.core.url_to_fs(self.url)
        self.fs.makedirs(self.root, exist_ok=True)

    @property
    def is_local(self) -> bool:
        """A folder on this machine (paths can be opened and resolved directly)."""
        return "file" in (self.fs.protocol if isinstance(self.fs.protocol, tuple) else (self.fs.protocol,))

    def path(self, key: str) -> str:
        """The filesystem path of a key (for local stores, an ordinary path a worker can open)."""
        return posixpath.join(self.root, check_key(key))

    def exists(self, key: str) -> bool:
        return self.fs.exists(self.path(key))

    def put_bytes(self, key: str, data: bytes) -> str:
        path = self.path(key)
        self.fs.makedirs(posixpath.dirname(path), exist_ok=True)
        tmp = f"{path}.tmp"
        with self.fs.open(tmp, "wb") as fh:
            fh.write(data)
        self.fs.mv(tmp, path)  # readers never see half a file
        return key

    def get_bytes(self, key: str) -> bytes:
        try:
            with self.fs.open(self.path(key), "rb") as fh:
                return fh.read()
        except FileNotFoundError as exc:
            raise ArtifactError(f"artifact {key!r} is missing") from exc

    def open(self, key: str, mode: str = "rb"):
        path = self.path(key)
        if "w" in mode:
            self.fs.makedirs(posixpath.dirname(path), exist_ok=True)
        return self.fs.open(path, mode)

    def size(self, key: str) -> int:
        return int(self.fs.size(self.path(key)))

    def list(self, prefix: str) -> list[str]:
        base = self.path(prefix)
        if not self.fs.exists(base):
            return []
        root = self.root.rstrip("/") + "/"
        return sorted(p.removeprefix(root) for p in self.fs.find(base) if not p.endswith(".tmp"))

    def put_file(self, key: str, local_path: str) -> str:
        """Upload a local file under ``key`` (atomically, like put_bytes)."""
        path = self.path(key)
        self.fs.makedirs(posixpath.dirname(path), exist_ok=True)
        self.fs.put_file(local_path, f"{path}.tmp")
        self.fs.mv(f"{path}.tmp", path)
        return key

    def get_file(self, key: str, local_path: str) -> str:
        """Download ``key`` to a local file; a missing artifact is an ArtifactError."""
        if not self.exists(key):
            raise ArtifactError(f"artifact {key!r} is missing")
        self.fs.get_file(self.path(key), local_path)
        return local_path
