"""Sessions: listing, lookup, and handing finished trajectories to analytics."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.analytics.db import AnalyticsDB
from backend.db.base import utcnow
from backend.db.session import session_scope
from backend.domain.quality import quality, session_review_reason
from backend.modelversions.models import ModelVersion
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


def trajectory_quality(path: Path) -> dict[str, Any]:
    """The quality figures of a trajectory file (see backend.domain.quality)."""
    import pyarrow.parquet as pq

    t = pq.read_table(path, columns=["zone_id", "position_sigma_m", "zone_confidence"])
    return quality(
        t.column("zone_id").to_numpy(zero_copy_only=False),
        t.column("position_sigma_m").to_numpy(zero_copy_only=False),
        t.column("zone_confidence").to_numpy(zero_copy_only=False),
    )


def ingest_written_sessions(url: str, analytics: AnalyticsDB, *, data_dir: Path) -> int:
    """Ingest every session whose trajectory file is written; idempotent, so safe to rerun.

    A localized session whose share of unlocalized frames is too large is not ingested: it
    ends as needs_review with the reason in its summary, until an administrator includes it
    (`include_session`). Every localized session gets its quality figures in the summary."""
    with session_scope(url) as db:
        pending = list(
            db.execute(
                select(
                    CartSession.id,
                    CartSession.trajectory_path,
                    CartSession.source,
                    CartSession.model_version_id,
                ).where(CartSession.status == SessionStatus.written.value)
            ).all()
        )
        model_ids = {m for *_, m in pending if m is not None}
        model_metrics = {
            mv.id: mv.metrics or {}
            for mv in db.execute(
                select(ModelVersion).where(ModelVersion.id.in_(model_ids))
            ).scalars()
        }
    done = 0
    for sid, rel, source, model_id in pending:
        path = data_dir / rel if rel else None
        reason = None
        q: dict[str, Any] | None = None
        try:
            if path is None or not path.is_file():
                raise FileNotFoundError(f"trajectory file {path} is missing")
            if source == "localized":
                q = trajectory_quality(path)
                reason = session_review_reason(
                    q, None if model_id is None else model_metrics.get(model_id)
                )
            if reason is None:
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
                if q is not None:
                    s.summary = {**(s.summary or {}), "quality": q, "review_reason": reason}
                if reason is not None:
                    s.status = SessionStatus.needs_review.value
                    log.warning("session %s needs review: %s", sid, reason)
                    continue
                s.status = SessionStatus.ready.value
                s.ingested_at = utcnow()
        done += 1
    return done


class NotReviewable(ValueError):
    """The session is not waiting for review."""


def include_session(
    db: Session, analytics: AnalyticsDB, session_id: str, *, data_dir: Path, by: str
) -> CartSession:
    """An administrator includes a session that needs review: ingest it, mark it ready, and
    keep who included it in its summary (the caller's unit of work commits)."""
    s = db.get(CartSession, session_id)
    if s is None:
        raise LookupError(f"no session {session_id!r}")
    if s.status != SessionStatus.needs_review.value:
        raise NotReviewable(f"session {session_id!r} is {s.status}, not waiting for review")
    path = data_dir / s.trajectory_path if s.trajectory_path else None
    if path is None or not path.is_file():
        raise FileNotFoundError(f"the trajectory file of session {session_id!r} is missing")
    analytics.ingest_session(path, session_id)
    s.status = SessionStatus.ready.value
    s.ingested_at = utcnow()
    s.summary = {**(s.summary or {}), "included_by": by, "included_at": utcnow().isoformat()}
    db.flush()
    return s
