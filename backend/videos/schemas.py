"""API shapes for videos and uploads."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, ConfigDict, Field

from backend.jobs.schemas import JobOut


class VideoOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    id: str
    store_id: str
    sha256: str
    size_bytes: int
    original_name: str
    container: str | None
    codec: str | None
    duration_s: float | None
    fps: float | None
    width: int | None
    height: int | None
    uploaded_at: datetime
    recorded_at: datetime | None
    raw_deleted_at: datetime | None


class UploadOut(BaseModel):
    video: VideoOut
    job: JobOut | None
    session_id: str | None
    created: bool
    note: str | None = Field(
        None, description="why nothing new was queued (the same file was uploaded before)"
    )
