"""Database engine, sessions and schema migrations (alembic) for SQLite and PostgreSQL."""

from __future__ import annotations

import fcntl
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO

from alembic import command
from alembic.config import Config
from sqlalchemy import Engine, create_engine, event
from sqlalchemy.orm import Session, sessionmaker

from pipeline.private_files import make_private

MIGRATIONS_DIR = Path(__file__).resolve().parents[1] / "migrations"


def make_engine(url: str) -> Engine:
    if url.startswith("sqlite"):
        path = url.split("///", 1)[-1]
        if path and path != ":memory:":
            Path(path).parent.mkdir(parents=True, exist_ok=True)
        engine = create_engine(url, connect_args={"timeout": 30, "check_same_thread": False})

        @event.listens_for(engine, "connect")
        def _sqlite_pragmas(conn, _record) -> None:  # type: ignore[no-untyped-def]
            conn.isolation_level = None  # SQLAlchemy emits BEGIN itself (below): savepoints and IMMEDIATE work
            cur = conn.cursor()
            cur.execute("PRAGMA journal_mode=WAL")  # readers never block the dispatcher's writes
            cur.execute("PRAGMA synchronous=NORMAL")
            cur.execute("PRAGMA foreign_keys=ON")
            cur.execute("PRAGMA busy_timeout=30000")
            cur.close()

        @event.listens_for(engine, "begin")
        def _sqlite_begin(conn) -> None:  # type: ignore[no-untyped-def]
            # A write transaction takes the write lock at its start: one that read first and wrote later would
            # fail at once (SQLITE_BUSY_SNAPSHOT) whenever another writer committed in between.
            conn.exec_driver_sql("BEGIN IMMEDIATE" if conn.get_execution_options().get("write") else "BEGIN")

        return engine
    return create_engine(url, pool_pre_ping=True, pool_size=10, max_overflow=10)


def alembic_config(url: str) -> Config:
    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    config.set_main_option("sqlalchemy.url", url.replace("%", "%%"))
    return config


def migrate(url: str, revision: str = "head") -> None:
    """Bring the schema at `url` up to `revision` (idempotent)."""
    command.upgrade(alembic_config(url), revision)


class DispatcherLockError(RuntimeError):
    pass


class Database:
    """An engine plus a session factory; ``with db.session() as s:`` commits or rolls back."""

    def __init__(self, url: str, migrate_schema: bool = True):
        self.url = url
        if url.startswith("sqlite") and (path := url.split("///", 1)[-1]) and path != ":memory:":
            make_private(Path(path))  # the record (and so its WAL and SHM files, which SQLite gives its mode)
        if migrate_schema:
            migrate(url)
        self.engine = make_engine(url)
        self._sessions = sessionmaker(self.engine, expire_on_commit=False)
        self._write_sessions = sessionmaker(self.engine.execution_options(write=True), expire_on_commit=False)

    @property
    def dialect(self) -> str:
        return self.engine.dialect.name

    @contextmanager
    def session(self, write: bool = False) -> Iterator[Session]:
        """A transaction, committed on success; ``write`` for one that reads and then writes under contention
        (on SQLite it then holds the write lock from its start; PostgreSQL needs nothing)."""
        with (self._write_sessions if write else self._sessions)() as session, session.begin():
            yield session

    def dispose(self) -> None:
        self.engine.dispose()

    def dispatcher_lock(self) -> IO[str] | None:
        """SQLite has no row locks to share work safely: hold an exclusive file lock beside the database
        while a dispatcher runs, so a second one fails clearly. PostgreSQL needs none (SKIP LOCKED)."""
        if self.dialect != "sqlite":
            return None
        database = self.engine.url.database
        if not database or database == ":memory:":
            return None
        handle = open(f"{database}.dispatcher.lock", "w")  # noqa: SIM115 - held until release
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError as exc:
            handle.close()
            raise DispatcherLockError(
                f"another dispatcher is running on {database}; SQLite supports one (use PostgreSQL for several)"
            ) from exc
        return handle
