"""API shapes for sessions and trajectories."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, ConfigDict


class SessionOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    id: str
    store_id: str
    video_id: str | None
    file_name: str | None = None  # the uploaded file's name (None: not from an upload)
    file_size_bytes: int | None = None
    model_version_id: int | None
    source: str
    status: str
    start_ts: datetime
    duration_s: float | None
    frames: int | None
    distance_m: float | None
    summary: dict[str, Any]
    error: str | None
    created_at: datetime
    ingested_at: datetime | None


class TrajectoryOut(BaseModel):
    """Columns of a session's points, one array per column (compact for plotting)."""

    session_id: str
    n: int
    frame_index: list[int]
    t: list[float]
    ts: list[datetime]
    x: list[float]
    y: list[float]
    u: list[float]
    v: list[float]
    heading_deg: list[float]
    zone_id: list[int]
    zone_confidence: list[float | None]
    position_sigma_m: list[float | None]
    source: str
