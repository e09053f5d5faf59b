"""The SQL record (SQLAlchemy 2.x typed ORM): batches, prompts, motions, stage runs, API keys.

Works on SQLite (embedded default) and PostgreSQL; migrations in ``migrations/`` create the same
schema. Timestamps are timezone-aware UTC.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any, ClassVar

from sqlalchemy import (
    JSON,
    BigInteger,
    DateTime,
    ForeignKey,
    Index,
    Integer,
    String,
    Text,
    TypeDecorator,
    UniqueConstraint,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

# BIGINT on PostgreSQL; INTEGER on SQLite, where only INTEGER PRIMARY KEY autoincrements.
Id = BigInteger().with_variant(Integer, "sqlite")


class UtcDateTime(TypeDecorator[datetime]):
    """Aware UTC datetimes on both backends (SQLite stores naive values)."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Any) -> datetime | None:
        if value is not None and value.tzinfo is None:
            raise ValueError("naive datetime; use datetime.now(UTC)")
        return value.astimezone(UTC) if value is not None else None

    def process_result_value(self, value: datetime | None, dialect: Any) -> datetime | None:
        if value is not None and value.tzinfo is None:
            return value.replace(tzinfo=UTC)
        return value


def utcnow() -> datetime:
    return datetime.now(UTC)


class Base(DeclarativeBase):
    type_annotation_map: ClassVar[dict[Any, Any]] = {dict[str, Any]: JSON, datetime: UtcDateTime}


class Batch(Base):
    __tablename__ = "batches"
    # An idempotency key belongs to the API key that used it.
    __table_args__ = (UniqueConstraint("submitted_by", "idempotency_key", name="uq_batches_submitter_idempotency"),)

    id: Mapped[int] = mapped_column(Id, primary_key=True, autoincrement=True)
    name: Mapped[str] = mapped_column(String(200), default="")
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    cancelled_at: Mapped[datetime | None] = mapped_column(default=None)
    # Everything that explains a result later: stage list, stage settings, gate thresholds.
    settings: Mapped[dict[str, Any]] = mapped_column(default=dict)
    candidates_per_prompt: Mapped[int] = mapped_column(Integer, default=1)
    idempotency_key: Mapped[str | None] = mapped_column(String(200), default=None)
    request_digest: Mapped[str | None] = mapped_column(String(64), default=None)  # sha256 of the request it answered
    submitted_by: Mapped[int | None] = mapped_column(ForeignKey("api_keys.id"), default=None)

    prompts: Mapped[list[Prompt]] = relationship(back_populates="batch", order_by="Prompt.index")


class Prompt(Base):
    __tablename__ = "prompts"
    __table_args__ = (UniqueConstraint("batch_id", "index"),)

    id: Mapped[int] = mapped_column(Id, primary_key=True, autoincrement=True)
    batch_id: Mapped[int] = mapped_column(ForeignKey("batches.id", ondelete="CASCADE"), index=True)
    index: Mapped[int] = mapped_column(Integer)
    text: Mapped[str] = mapped_column(Text)
    # The proposal's other fields (generation prompt, description, instruction, behaviours).
    details: Mapped[dict[str, Any]] = mapped_column(default=dict)

    batch: Mapped[Batch] = relationship(back_populates="prompts")


class Motion(Base):
    __tablename__ = "motions"
    __table_args__ = (
        UniqueConstraint("prompt_id", "candidate"),
        Index("ix_motions_batch_state", "batch_id", "state"),
        Index("ix_motions_state", "state"),
    )

    id: Mapped[int] = mapped_column(Id, primary_key=True, autoincrement=True)
    batch_id: Mapped[int] = mapped_column(ForeignKey("batches.id", ondelete="CASCADE"))
    prompt_id: Mapped[int] = mapped_column(ForeignKey("prompts.id", ondelete="CASCADE"))
    candidate: Mapped[int] = mapped_column(Integer, default=0)
    state: Mapped[str] = mapped_column(String(32), default="pending")
    # For rejected / failed: the stage where it ended and why.
    end_stage: Mapped[str | None] = mapped_column(String(32), default=None)
    reason: Mapped[str | None] = mapped_column(Text, default=None)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(default=utcnow)

    runs: Mapped[list[StageRun]] = relationship(back_populates="motion", order_by="StageRun.id")
    prompt: Mapped[Prompt] = relationship()


class StageRun(Base):
    __tablename__ = "stage_runs"
    __table_args__ = (
        UniqueConstraint("motion_id", "stage", "attempt"),
        Index("ix_stage_runs_state_ready", "state", "not_before"),
        Index("ix_stage_runs_lease", "state", "lease_expires_at"),
        # The funnel's counts, overall and per batch.
        Index("ix_stage_runs_stage_state", "stage", "state", "attempt"),
        Index("ix_stage_runs_batch_stage_state", "batch_id", "stage", "state", "attempt"),
    )

    id: Mapped[int] = mapped_column(Id, primary_key=True, autoincrement=True)
    motion_id: Mapped[int] = mapped_column(ForeignKey("motions.id", ondelete="CASCADE"), index=True)
    # Copied from the motion so that per-batch statistics need no join.
    batch_id: Mapped[int] = mapped_column(ForeignKey("batches.id", ondelete="CASCADE"))
    stage: Mapped[str] = mapped_column(String(32))
    attempt: Mapped[int] = mapped_column(Integer, default=1)
    state: Mapped[str] = mapped_column(String(16), default="queued")
    not_before: Mapped[datetime] = mapped_column(default=utcnow)  # retry backoff
    dispatcher: Mapped[str | None] = mapped_column(String(100), default=None)
    worker: Mapped[str | None] = mapped_column(String(200), default=None)
    lease_expires_at: Mapped[datetime | None] = mapped_column(default=None)
    heartbeat_at: Mapped[datetime | None] = mapped_column(default=None)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(default=None)
    finished_at: Mapped[datetime | None] = mapped_column(default=None)
    metrics: Mapped[dict[str, Any]] = mapped_column(default=dict)
    outputs: Mapped[dict[str, Any]] = mapped_column(default=dict)  # name → artifact key
    reason: Mapped[str | None] = mapped_column(Text, default=None)  # a gate's human-readable reason
    error: Mapped[str | None] = mapped_column(Text, default=None)

    motion: Mapped[Motion] = relationship(back_populates="runs")


class ApiKey(Base):
    __tablename__ = "api_keys"

    id: Mapped[int] = mapped_column(Id, primary_key=True, autoincrement=True)
    name: Mapped[str] = mapped_column(String(200))
    prefix: Mapped[str] = mapped_column(String(16), index=True)  # shown to people; not secret
    digest: Mapped[str] = mapped_column(String(128), unique=True)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    revoked_at: Mapped[datetime | None] = mapped_column(default=None)
