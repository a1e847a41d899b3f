"""The job queue: claim with a lease, heartbeat, retry with backoff, fail with words.

SQLite (embedded default): BEGIN IMMEDIATE + conditional UPDATE ... RETURNING.
PostgreSQL (N workers, N machines): SELECT ... FOR UPDATE SKIP LOCKED.
Every state change after the claim is conditional on (worker_id, state='running'), so a
worker whose lease expired and was taken over can no longer touch the job.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Any

from sqlalchemy import Engine, func, select, update
from sqlalchemy.orm import Session

from backend.db.base import utcnow
from backend.db.session import engine_for
from backend.jobs.models import Job, JobState

ACTIVE = (JobState.queued.value, JobState.running.value)


class Beat(enum.StrEnum):
    """What a heartbeat learned about the job."""

    ok = "ok"
    cancel = "cancel"  # someone asked to cancel it
    lost = "lost"  # the lease was lost (expired and reclaimed, or the job ended)


@dataclass(frozen=True)
class ClaimedJob:
    id: int
    kind: str
    payload: dict[str, Any]
    attempts: int
    max_attempts: int
    video_id: str | None
    store_id: str | None
    session_id: str | None


def enqueue(
    db: Session,
    *,
    kind: str,
    payload: dict[str, Any] | None = None,
    video_id: str | None = None,
    store_id: str | None = None,
    session_id: str | None = None,
    created_by: int | None = None,
    max_attempts: int = 3,
) -> Job:
    """Add a queued job to the session (the caller's boundary commits)."""
    job = Job(
        kind=kind,
        payload=payload or {},
        video_id=video_id,
        store_id=store_id,
        session_id=session_id,
        created_by=created_by,
        max_attempts=max_attempts,
        state=JobState.queued.value,
        run_after=utcnow(),
    )
    db.add(job)
    db.flush()
    return job


def request_cancel(db: Session, job: Job) -> Job:
    """Cancel a queued job now, or ask its worker to stop a running one."""
    if job.state == JobState.queued.value:
        job.state = JobState.cancelled.value
        job.finished_at = utcnow()
        job.error = "cancelled before it started"
    elif job.state == JobState.running.value:
        job.cancel_requested = True
    return job


class JobQueue:
    """Worker-side queue operations, each in its own short transaction."""

    def __init__(
        self,
        url: str,
        *,
        lease_seconds: float = 30.0,
        backoff_seconds: float = 5.0,
    ) -> None:
        self.url = url
        engine = engine_for(url)
        self.is_sqlite = engine.dialect.name == "sqlite"
        # Every queue transaction writes; on SQLite take the write lock up front (a deferred
        # transaction that reads first fails at once when another writer got in between).
        self.engine: Engine = (
            engine.execution_options(sqlite_begin="IMMEDIATE") if self.is_sqlite else engine
        )
        self.lease = timedelta(seconds=lease_seconds)
        self.backoff_seconds = backoff_seconds

    def _backoff(self, attempts: int) -> timedelta:
        return timedelta(seconds=self.backoff_seconds * (2 ** max(attempts - 1, 0)))

    def claim(self, worker_id: str) -> ClaimedJob | None:
        """Take the oldest runnable job, or None; expired leases are requeued first."""
        now = utcnow()
        with self.engine.begin() as conn:
            self._reap_expired(conn, now)
            candidate = (
                select(Job.id)
                .where(Job.state == JobState.queued.value, Job.run_after <= now)
                .order_by(Job.run_after, Job.id)
                .limit(1)
            )
            if self.is_sqlite:
                job_id = conn.execute(candidate).scalar()
            else:
                job_id = conn.execute(candidate.with_for_update(skip_locked=True)).scalar()
            if job_id is None:
                return None
            row = conn.execute(
                update(Job)
                .where(Job.id == job_id, Job.state == JobState.queued.value)
                .values(
                    state=JobState.running.value,
                    worker_id=worker_id,
                    attempts=Job.attempts + 1,
                    lease_expires_at=now + self.lease,
                    heartbeat_at=now,
                    started_at=now,
                    progress=0.0,
                    stage="starting",
                )
                .returning(
                    Job.id,
                    Job.kind,
                    Job.payload,
                    Job.attempts,
                    Job.max_attempts,
                    Job.video_id,
                    Job.store_id,
                    Job.session_id,
                )
            ).one_or_none()
        if row is None:
            return None
        return ClaimedJob(*row)

    def _reap_expired(self, conn: Any, now: datetime) -> None:
        expired = (Job.state == JobState.running.value, Job.lease_expires_at < now)
        conn.execute(
            update(Job)
            .where(*expired, Job.attempts >= Job.max_attempts)
            .values(
                state=JobState.failed.value,
                finished_at=now,
                worker_id=None,
                lease_expires_at=None,
                error=func.coalesce(Job.error + " / ", "")
                + "gave up: the worker running this job stopped responding on its last attempt",
            )
        )
        rows = conn.execute(
            select(Job.id, Job.attempts).where(*expired, Job.attempts < Job.max_attempts)
        ).all()
        for job_id, attempts in rows:
            conn.execute(
                update(Job)
                .where(Job.id == job_id, *expired)
                .values(
                    state=JobState.queued.value,
                    worker_id=None,
                    lease_expires_at=None,
                    run_after=now + self._backoff(attempts),
                    error=f"attempt {attempts}: the worker stopped responding (lease expired); retrying",
                )
            )

    def _owned(self, job_id: int, worker_id: str) -> tuple[Any, ...]:
        return (Job.id == job_id, Job.worker_id == worker_id, Job.state == JobState.running.value)

    def heartbeat(self, job_id: int, worker_id: str) -> Beat:
        """Extend the lease; tell the worker if it should stop."""
        now = utcnow()
        with self.engine.begin() as conn:
            res = conn.execute(
                update(Job)
                .where(*self._owned(job_id, worker_id))
                .values(heartbeat_at=now, lease_expires_at=now + self.lease)
                .returning(Job.cancel_requested)
            ).one_or_none()
        if res is None:
            return Beat.lost
        return Beat.cancel if res[0] else Beat.ok

    def set_progress(self, job_id: int, worker_id: str, percent: float, stage: str) -> bool:
        """Record progress (0..100) and the stage name; False if the job is no longer ours."""
        now = utcnow()
        with self.engine.begin() as conn:
            res = conn.execute(
                update(Job)
                .where(*self._owned(job_id, worker_id))
                .values(
                    progress=max(0.0, min(100.0, float(percent))),
                    stage=stage[:40],
                    heartbeat_at=now,
                    lease_expires_at=now + self.lease,
                )
            )
        return bool(res.rowcount)

    def _finish(self, job_id: int, worker_id: str, **values: Any) -> bool:
        """End a job this worker owns; False if it is no longer ours."""
        with self.engine.begin() as conn:
            res = conn.execute(
                update(Job)
                .where(*self._owned(job_id, worker_id))
                .values(finished_at=utcnow(), lease_expires_at=None, **values)
            )
        return bool(res.rowcount)

    def succeed(self, job_id: int, worker_id: str) -> bool:
        return self._finish(
            job_id,
            worker_id,
            state=JobState.succeeded.value,
            progress=100.0,
            stage="done",
            error=None,
        )

    def fail(self, job_id: int, worker_id: str, error: str, *, retryable: bool) -> str | None:
        """Retry with backoff while attempts remain (if retryable), else fail; returns the new state."""
        now = utcnow()
        with self.engine.begin() as conn:
            row = conn.execute(
                select(Job.attempts, Job.max_attempts).where(*self._owned(job_id, worker_id))
            ).one_or_none()
            if row is None:
                return None
            attempts, max_attempts = row
            if retryable and attempts < max_attempts:
                values: dict[str, Any] = {
                    "state": JobState.queued.value,
                    "run_after": now + self._backoff(attempts),
                    "error": f"attempt {attempts} of {max_attempts} failed: {error}; retrying",
                }
            else:
                if retryable:
                    error = f"failed after {attempts} attempts: {error}"
                values = {"state": JobState.failed.value, "finished_at": now, "error": error}
            conn.execute(
                update(Job)
                .where(*self._owned(job_id, worker_id))
                .values(worker_id=None, lease_expires_at=None, **values)
            )
        return str(values["state"])

    def mark_cancelled(self, job_id: int, worker_id: str) -> bool:
        return self._finish(
            job_id, worker_id, state=JobState.cancelled.value, error="cancelled while running"
        )
