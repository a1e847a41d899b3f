"""Liveness and readiness."""

from __future__ import annotations

from fastapi import APIRouter
from pydantic import BaseModel
from sqlalchemy import func, select, text

from backend.api.deps import Analytics, DbSession
from backend.jobs.models import Job

router = APIRouter(prefix="/api", tags=["health"])


class Health(BaseModel):
    status: str
    database: str
    analytics_points: int
    jobs_queued: int
    jobs_running: int


@router.get("/health", response_model=Health)
def health(db: DbSession, analytics: Analytics) -> Health:
    """The API, its metadata DB and its analytics DB answer."""
    db.execute(text("SELECT 1"))
    counts = dict(
        db.execute(
            select(Job.state, func.count())
            .where(Job.state.in_(("queued", "running")))
            .group_by(Job.state)
        ).all()
    )
    with analytics.cursor() as cur:
        row = cur.execute("SELECT count(*) FROM points").fetchone()
    return Health(
        status="ok",
        database=db.get_bind().dialect.name,
        analytics_points=int(row[0]) if row else 0,
        jobs_queued=int(counts.get("queued", 0)),
        jobs_running=int(counts.get("running", 0)),
    )
