"""Job routes: list, detail with progress, cancel."""

from __future__ import annotations

import statistics
from typing import Annotated

from fastapi import APIRouter, HTTPException, Path, Query, Request
from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.api.deps import DbSession, SettingsDep
from backend.api.security import MAX_DB_INT, owner_scope
from backend.core.settings import Settings
from backend.jobs import queue
from backend.jobs.models import Job, JobState
from backend.jobs.schemas import JobOut
from backend.stores.models import Store
from backend.videos.models import Video

router = APIRouter(prefix="/api/jobs", tags=["jobs"])

RECENT_JOBS = 20


def _median_run_s(db: Session, kind: str) -> float | None:
    """The median run time of the kind's last succeeded jobs (None before the first one)."""
    rows = db.execute(
        select(Job.started_at, Job.finished_at)
        .where(Job.kind == kind, Job.state == JobState.succeeded.value)
        .where(Job.started_at.is_not(None), Job.finished_at.is_not(None))
        .order_by(Job.finished_at.desc())
        .limit(RECENT_JOBS)
    ).all()
    runs = [(f - s).total_seconds() for s, f in rows if s and f]
    return float(statistics.median(runs)) if runs else None


def job_views(db: Session, jobs: list[Job], settings: Settings | None = None) -> list[JobOut]:
    """Jobs with their file, store, queue position and an estimate from recent job times."""
    if not jobs:
        return []
    video_ids = {j.video_id for j in jobs if j.video_id}
    videos = (
        {v.id: v for v in db.execute(select(Video).where(Video.id.in_(video_ids))).scalars()}
        if video_ids
        else {}
    )
    store_ids = {j.store_id for j in jobs if j.store_id}
    stores = (
        {i: n for i, n in db.execute(select(Store.id, Store.name).where(Store.id.in_(store_ids)))}
        if store_ids
        else {}
    )
    queued = db.execute(
        select(Job.id).where(Job.state == JobState.queued.value).order_by(Job.run_after, Job.id)
    ).scalars()
    position = {jid: n + 1 for n, jid in enumerate(queued)}
    workers = settings.worker_concurrency if settings else 1
    medians: dict[str, float | None] = {}
    out = []
    for j in jobs:
        view = JobOut.model_validate(j)
        video = videos.get(j.video_id) if j.video_id else None
        if video is not None:
            view.file_name = video.original_name
            view.size_bytes = video.size_bytes
        view.store_name = stores.get(j.store_id) if j.store_id else None
        if j.kind not in medians:
            medians[j.kind] = _median_run_s(db, j.kind)
        run = medians[j.kind]
        if j.state == JobState.queued.value and j.id in position:
            view.queue_position = position[j.id]
            if run is not None:
                # the jobs ahead share the workers, then this one runs
                ahead = position[j.id] - 1
                view.estimate_s = round(run * (ahead // workers + 1), 1)
        elif j.state == JobState.running.value and run is not None:
            view.estimate_s = round(max(0.0, run * (1.0 - (j.progress or 0.0) / 100.0)), 1)
        out.append(view)
    return out


@router.get("", response_model=list[JobOut])
def list_jobs(
    request: Request,
    db: DbSession,
    settings: SettingsDep,
    state: str | None = Query(None, max_length=16),
    store_id: str | None = Query(None, max_length=64),
    limit: int = Query(100, ge=1, le=1000),
) -> list[JobOut]:
    """Jobs, newest first."""
    q = select(Job).order_by(Job.id.desc()).limit(limit)
    if state:
        q = q.where(Job.state == state)
    if store_id:
        q = q.where(Job.store_id == store_id)
    if (owner := owner_scope(request)) is not None:
        q = q.where(Job.created_by == owner)
    return job_views(db, list(db.execute(q).scalars()), settings)


@router.get("/{job_id}", response_model=JobOut)
def get_job(
    job_id: Annotated[int, Path(ge=1, le=MAX_DB_INT)], db: DbSession, settings: SettingsDep
) -> JobOut:
    """One job with its progress (percent and stage), error text, queue position and estimate."""
    job = db.get(Job, job_id)
    if job is None:
        raise HTTPException(404, f"no job {job_id}")
    return job_views(db, [job], settings)[0]


@router.post("/{job_id}/cancel", response_model=JobOut)
def cancel_job(job_id: Annotated[int, Path(ge=1, le=MAX_DB_INT)], db: DbSession) -> Job:
    """Cancel a queued job, or ask the worker to stop a running one."""
    job = db.get(Job, job_id)
    if job is None:
        raise HTTPException(404, f"no job {job_id}")
    return queue.request_cancel(db, job)
