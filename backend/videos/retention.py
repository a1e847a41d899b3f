"""Raw video retention: delete a video's file once its session is ready and retention is over."""

from __future__ import annotations

import logging
from datetime import timedelta

from sqlalchemy import select

from backend.core.settings import Settings
from backend.db.base import utcnow
from backend.db.session import session_scope
from backend.sessions.models import CartSession, SessionStatus
from backend.videos.models import Video

log = logging.getLogger("egocart.retention")


def sweep_raw_videos(settings: Settings) -> int:
    """Remove raw files of processed videos older than the retention; returns how many."""
    cutoff = utcnow() - timedelta(days=settings.keep_raw_videos_days)
    removed = 0
    with session_scope(settings.sqlalchemy_url) as db:
        rows = db.execute(
            select(Video)
            .join(CartSession, CartSession.video_id == Video.id)
            .where(
                CartSession.status == SessionStatus.ready.value,
                CartSession.source == "localized",
                Video.raw_deleted_at.is_(None),
                Video.uploaded_at <= cutoff,
            )
        ).scalars()
        for video in rows:
            if video.storage_path:
                (settings.data_dir / video.storage_path).unlink(missing_ok=True)
            video.raw_deleted_at = utcnow()
            video.storage_path = None
            removed += 1
            log.info(
                "deleted raw video %s after processing (retention %s days)",
                video.id,
                settings.keep_raw_videos_days,
            )
    return removed
