"""The job queue's contract on both databases: claim, lease, retry, fail, cancel."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from backend.db.migrate import upgrade
from backend.db.session import session_scope
from backend.jobs import queue as q
from backend.jobs.models import Job
from backend.jobs.queue import Beat, JobQueue


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def db_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    if request.param == "sqlite":
        url = f"sqlite:///{tmp_path / 'q.db'}"
        upgrade(url)
        yield url
    else:
        url = request.getfixturevalue("pg_url")
        upgrade(url)
        yield url


def _add(url: str, n: int = 1, **kw: object) -> list[int]:
    with session_scope(url) as db:
        return [q.enqueue(db, kind="record", payload={"i": i}, **kw).id for i in range(n)]  # type: ignore[arg-type]


def _job(url: str, job_id: int) -> Job:
    with session_scope(url) as db:
        job = db.get(Job, job_id)
        assert job is not None
        db.expunge(job)
        return job


def test_claim_takes_each_job_once_in_order(db_url: str) -> None:
    ids = _add(db_url, 3)
    queue = JobQueue(db_url)
    claimed = [queue.claim("w1"), queue.claim("w2"), queue.claim("w1")]
    assert [c.id for c in claimed if c] == ids
    assert queue.claim("w3") is None
    assert _job(db_url, ids[0]).state == "running"
    assert _job(db_url, ids[0]).attempts == 1


def test_progress_and_success_only_by_the_owner(db_url: str) -> None:
    (jid,) = _add(db_url)
    queue = JobQueue(db_url)
    assert queue.claim("owner") is not None
    assert not queue.set_progress(jid, "intruder", 50, "decode")
    assert queue.set_progress(jid, "owner", 42.5, "decode")
    job = _job(db_url, jid)
    assert (job.progress, job.stage) == (42.5, "decode")
    assert not queue.succeed(jid, "intruder")
    assert queue.succeed(jid, "owner")
    assert _job(db_url, jid).state == "succeeded"


def test_retry_with_backoff_then_fail_with_a_readable_error(db_url: str) -> None:
    (jid,) = _add(db_url, max_attempts=2)
    queue = JobQueue(db_url, backoff_seconds=0.3)
    assert queue.claim("w")
    assert queue.fail(jid, "w", "decoder hiccup", retryable=True) == "queued"
    assert queue.claim("w") is None, "backoff: not runnable yet"
    time.sleep(0.35)
    assert queue.claim("w")
    assert queue.fail(jid, "w", "decoder hiccup", retryable=True) == "failed"
    job = _job(db_url, jid)
    assert job.state == "failed"
    assert job.error == "failed after 2 attempts: decoder hiccup"


def test_permanent_failure_does_not_retry(db_url: str) -> None:
    (jid,) = _add(db_url, max_attempts=5)
    queue = JobQueue(db_url)
    queue.claim("w")
    assert queue.fail(jid, "w", "no localization model for this store", retryable=False) == "failed"
    assert _job(db_url, jid).attempts == 1


def test_expired_lease_is_requeued_and_the_old_owner_locked_out(db_url: str) -> None:
    (jid,) = _add(db_url, max_attempts=3)
    queue = JobQueue(db_url, lease_seconds=0.3, backoff_seconds=0.0)
    assert queue.claim("dead-worker")
    time.sleep(0.4)
    again = queue.claim("live-worker")
    assert again is not None and again.id == jid and again.attempts == 2
    assert queue.heartbeat(jid, "dead-worker") is Beat.lost
    assert not queue.succeed(jid, "dead-worker")
    assert queue.succeed(jid, "live-worker")


def test_last_attempt_lost_fails_the_job(db_url: str) -> None:
    (jid,) = _add(db_url, max_attempts=1)
    queue = JobQueue(db_url, lease_seconds=0.2)
    queue.claim("w")
    time.sleep(0.3)
    assert queue.claim("w2") is None
    job = _job(db_url, jid)
    assert job.state == "failed"
    assert "stopped responding" in (job.error or "")


def test_cancel_queued_and_running(db_url: str) -> None:
    a, b = _add(db_url, 2)
    queue = JobQueue(db_url)
    assert queue.claim("w")  # takes a
    with session_scope(db_url) as db:
        q.request_cancel(db, db.get(Job, b))  # type: ignore[arg-type]
        q.request_cancel(db, db.get(Job, a))  # type: ignore[arg-type]
    assert _job(db_url, b).state == "cancelled"
    assert queue.heartbeat(a, "w") is Beat.cancel
    assert queue.mark_cancelled(a, "w")
    assert _job(db_url, a).state == "cancelled"
