"""Job routes: list, detail with progress, cancel."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, HTTPException, Path, Query, Request
from sqlalchemy import select

from backend.api.deps import DbSession
from backend.api.security import MAX_DB_INT, owner_scope
from backend.jobs import queue
from backend.jobs.models import Job
from backend.jobs.schemas import JobOut

router = APIRouter(prefix="/api/jobs", tags=["jobs"])


@router.get("", response_model=list[JobOut])
def list_jobs(
    request: Request,
    db: DbSession,
    state: str | None = Query(None, max_length=16),
    store_id: str | None = Query(None, max_length=64),
    limit: int = Query(100, ge=1, le=1000),
) -> list[Job]:
    """Jobs, newest first."""
    q = select(Job).order_by(Job.id.desc()).limit(limit)
    if state:
        q = q.where(Job.state == state)
    if store_id:
        q = q.where(Job.store_id == store_id)
    if (owner := owner_scope(request)) is not None:
        q = q.where(Job.created_by == owner)
    return list(db.execute(q).scalars())


@router.get("/{job_id}", response_model=JobOut)
def get_job(job_id: Annotated[int, Path(ge=1, le=MAX_DB_INT)], db: DbSession) -> Job:
    """One job with its progress (percent and stage) and error text."""
    job = db.get(Job, job_id)
    if job is None:
        raise HTTPException(404, f"no job {job_id}")
    return job


@router.post("/{job_id}/cancel", response_model=JobOut)
def cancel_job(job_id: Annotated[int, Path(ge=1, le=MAX_DB_INT)], db: DbSession) -> Job:
    """Cancel a queued job, or ask the worker to stop a running one."""
    job = db.get(Job, job_id)
    if job is None:
        raise HTTPException(404, f"no job {job_id}")
    return queue.request_cancel(db, job)
