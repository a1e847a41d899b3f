"""A store's mapping videos (onboarding footage), apart from shopper videos and sessions."""

from __future__ import annotations

import enum
from datetime import datetime
from typing import Any

from sqlalchemy import JSON, BigInteger, ForeignKey, Integer, String, Text, UniqueConstraint
from sqlalchemy.orm import Mapped, mapped_column

from backend.db.base import Base, UTCDateTime, new_id, utcnow


class MappingState(enum.StrEnum):
    uploaded = "uploaded"  # waiting for its depth (optional) and a map request
    queued = "queued"
    mapping = "mapping"
    mapped = "mapped"  # pieces are on the store page for the admin to check
    failed = "failed"


class MappingVideo(Base):
    __tablename__ = "mapping_videos"
    __table_args__ = (UniqueConstraint("store_id", "sha256", name="uq_mapping_videos_store_sha"),)

    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    store_id: Mapped[str] = mapped_column(ForeignKey("stores.id", ondelete="CASCADE"), index=True)
    sha256: Mapped[str] = mapped_column(String(64))
    size_bytes: Mapped[int] = mapped_column(BigInteger)
    original_name: Mapped[str] = mapped_column(String(255))
    storage_path: Mapped[str] = mapped_column(String(500))
    depth_frames: Mapped[int] = mapped_column(Integer, default=0)
    state: Mapped[str] = mapped_column(String(16), default=MappingState.uploaded.value)
    error: Mapped[str | None] = mapped_column(Text)
    job_id: Mapped[int | None] = mapped_column(Integer)
    summary: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    uploaded_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    uploaded_by: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))
