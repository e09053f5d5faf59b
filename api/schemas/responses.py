"""What clients get back."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, Field


class UploadOut(BaseModel):
    key: str = Field(description="Name it as a prompt's `video` in POST /batches")
    bytes: int
    sha256: str
    width: int
    height: int
    fps: float
    frames: int


class BatchOut(BaseModel):
    id: int
    name: str
    created_at: datetime
    cancelled_at: datetime | None
    candidates_per_prompt: int
    prompts: int
    motions: int
    counts: dict[str, int] = Field(description="Motions per lifecycle state")
    finished: int
    settings: dict[str, Any]


class BatchPage(BaseModel):
    items: list[BatchOut]
    next_cursor: int | None


class MotionOut(BaseModel):
    id: int
    batch_id: int
    prompt: str
    candidate: int
    state: str
    end_stage: str | None
    reason: str | None
    updated_at: datetime
    video: str | None = Field(None, description="Download URL of the motion's latest video, if any")


class MotionPage(BaseModel):
    items: list[MotionOut]
    next_cursor: int | None


class StageRunOut(BaseModel):
    stage: str
    attempt: int
    state: str
    worker: str | None
    started_at: datetime | None
    finished_at: datetime | None
    lease_expires_at: datetime | None
    metrics: dict[str, Any]
    reason: str | None
    error: str | None
    artifacts: dict[str, str] = Field(description="Output name → download URL")


class MotionDetail(MotionOut):
    prompt_details: dict[str, Any]
    runs: list[StageRunOut]


class GateOut(BaseModel):
    stage: str
    entered: int
    passed: int
    rejected: int
    failed: int
    in_progress: int
    cancelled: int
    pass_rate: float | None


class StatsOut(BaseModel):
    batch_id: int | None
    total: int
    states: dict[str, int]
    funnel: list[GateOut]
    rejection_reasons: dict[str, dict[str, int]]
    distributions: dict[str, dict[str, dict[str, Any]]]
    imported: int = Field(0, description="Motions that brought their video (POST /uploads): in no generation row")
    tracking_paths: dict[str, dict[str, int]] = Field(
        default_factory=dict,
        description="Tracking decisions by the path each took: zero_shot (the universal policy as it is), fine_tune "
        "(from the universal weights), scratch, infeasible (refused by the pre-check, no policy ran); each "
        "{accepted, rejected}",
    )


class DatasetManifest(BaseModel):
    info: dict[str, Any]
    motions: list[dict[str, Any]]
    next_cursor: int | None


class DispatcherHealth(BaseModel):
    name: str
    alive: bool = Field(description="A step of its loop completed within the last minute")
    last_step_s: float
    in_flight: int
    unrecorded: int = Field(description="Finished tries waiting for the database")
    database_errors: int = Field(description="Consecutive steps the database refused")


class BacklogOut(BaseModel):
    pending: int
    queued: int = Field(description="Tries ready to run")
    running: int
    oldest_queued_s: float | None


class Health(BaseModel):
    status: str = Field(description="ok, or degraded when the database or this process's dispatcher is not")
    database: str
    version: str
    dispatcher: DispatcherHealth | None = Field(None, description="The dispatcher of this process, if it runs one")
    backlog: BacklogOut | None = None
