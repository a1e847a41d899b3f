"""Sessions: one localized (or simulated, or ground-truth) run of a cart through a store."""

from __future__ import annotations

import enum
from datetime import datetime
from typing import Any

from sqlalchemy import JSON, Float, ForeignKey, Integer, String, Text
from sqlalchemy.orm import Mapped, mapped_column, relationship

from backend.db.base import Base, UTCDateTime, utcnow
from backend.videos.models import Video


class SessionStatus(enum.StrEnum):
    pending = "pending"  # waiting for its job
    processing = "processing"  # the worker is localizing it
    written = "written"  # trajectory Parquet in place, waiting for the API to ingest
    ready = "ready"  # ingested into analytics
    # Written, but too many frames did not look like the store: not in analytics until an
    # administrator includes it (summary["review_reason"] says why).
    needs_review = "needs_review"
    failed = "failed"


class CartSession(Base):
    """A trajectory's metadata; its points live in DuckDB."""

    __tablename__ = "sessions"

    id: Mapped[str] = mapped_column(String(64), primary_key=True)
    store_id: Mapped[str] = mapped_column(ForeignKey("stores.id", ondelete="CASCADE"), index=True)
    video_id: Mapped[str | None] = mapped_column(
        ForeignKey("videos.id", ondelete="SET NULL"), index=True
    )
    model_version_id: Mapped[int | None] = mapped_column(
        ForeignKey("model_versions.id", ondelete="SET NULL")
    )
    source: Mapped[str] = mapped_column(String(16), default="localized")
    status: Mapped[str] = mapped_column(String(16), default=SessionStatus.pending.value)
    start_ts: Mapped[datetime] = mapped_column(UTCDateTime, index=True)
    duration_s: Mapped[float | None] = mapped_column(Float)
    frames: Mapped[int | None] = mapped_column(Integer)
    distance_m: Mapped[float | None] = mapped_column(Float)
    trajectory_path: Mapped[str | None] = mapped_column(String(500))
    summary: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    error: Mapped[str | None] = mapped_column(Text)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow, onupdate=utcnow)
    ingested_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    # The uploaded video this session came from (None for simulated / ground-truth sessions),
    # loaded with the session so lists can name the file without one query per row.
    video: Mapped[Video | None] = relationship(lazy="selectin", viewonly=True)

    @property
    def file_name(self) -> str | None:
        return self.video.original_name if self.video is not None else None

    @property
    def file_size_bytes(self) -> int | None:
        return self.video.size_bytes if self.video is not None else None
