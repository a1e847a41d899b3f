"""Sessions: listing, lookup, and handing finished trajectories to analytics."""

from __future__ import annotations

import logging
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.analytics.db import AnalyticsDB
from backend.db.base import utcnow
from backend.db.session import session_scope
from backend.sessions.models import CartSession, SessionStatus

log = logging.getLogger("egocart.ingest")


def list_sessions(
    db: Session,
    *,
    store_id: str | None = None,
    status: str | None = None,
    source: str | None = None,
    limit: int = 200,
    offset: int = 0,
    uploaded_by: int | None = None,
) -> list[CartSession]:
    """Sessions newest first, optionally filtered."""
    q = select(CartSession).order_by(CartSession.start_ts.desc(), CartSession.id)
    if store_id:
        q = q.where(CartSession.store_id == store_id)
    if status:
        q = q.where(CartSession.status == status)
    if source:
        q = q.where(CartSession.source == source)
    if uploaded_by is not None:
        from backend.videos.models import Video

        q = q.where(
            CartSession.video_id.in_(select(Video.id).where(Video.uploaded_by == uploaded_by))
        )
    return list(db.execute(q.limit(limit).offset(offset)).scalars())


def ingest_written_sessions(url: str, analytics: AnalyticsDB, *, data_dir: Path) -> int:
    """Ingest every session whose trajectory file is written; idempotent, so safe to rerun."""
    with session_scope(url) as db:
        pending = list(
            db.execute(
                select(CartSession.id, CartSession.trajectory_path).where(
                    CartSession.status == SessionStatus.written.value
                )
            ).all()
        )
    done = 0
    for sid, rel in pending:
        path = data_dir / rel if rel else None
        try:
            if path is None or not path.is_file():
                raise FileNotFoundError(f"trajectory file {path} is missing")
            analytics.ingest_session(path, sid)
        except Exception as exc:
            log.exception("ingesting session %s failed", sid)
            with session_scope(url) as db:
                s = db.get(CartSession, sid)
                if s is not None and s.status == SessionStatus.written.value:
                    s.status = SessionStatus.failed.value
                    s.error = f"could not load the trajectory into analytics: {exc}"
            continue
        with session_scope(url) as db:
            s = db.get(CartSession, sid)
            if s is not None and s.status == SessionStatus.written.value:
                s.status = SessionStatus.ready.value
                s.ingested_at = utcnow()
        done += 1
    return done
