"""API shapes for jobs."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, ConfigDict, Field


class JobOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    id: int
    kind: str
    state: str
    video_id: str | None
    store_id: str | None
    session_id: str | None
    attempts: int
    max_attempts: int
    progress: float
    stage: str | None
    error: str | None
    cancel_requested: bool
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    # what a person recognises the job by, and how long it will wait (filled by the routes)
    file_name: str | None = Field(None, description="the uploaded file's name")
    size_bytes: int | None = Field(None, description="the uploaded file's size")
    store_name: str | None = None
    queue_position: int | None = Field(None, description="1 = next to run; only for queued jobs")
    estimate_s: float | None = Field(
        None,
        description="seconds until done, from the median run time of recent jobs of this kind",
    )
