"""Worker processes share one queue: every job runs exactly once; a killed worker's job is finished by another."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest

from backend.core.settings import Settings
from backend.db.migrate import upgrade
from backend.db.session import session_scope
from backend.jobs import queue as q
from backend.jobs.models import Job
from tests.conftest import make_settings, settings_env

HANDLERS = "record=tests.support.jobs:record"


def _settings(tmp_path: Path, url: str = "") -> Settings:
    s = make_settings(tmp_path / "data", url, job_handlers=HANDLERS)
    upgrade(s.sqlalchemy_url)
    return s


def _enqueue(s: Settings, n: int, log: Path, sleep: float = 0.0) -> list[int]:
    with session_scope(s.sqlalchemy_url) as db:
        return [
            q.enqueue(db, kind="record", payload={"log": str(log), "sleep": sleep}).id
            for _ in range(n)
        ]


def _worker(s: Settings, *args: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-m", "backend.cli", "worker", *args],
        env=settings_env(s),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def _states(s: Settings) -> Counter[str]:
    with session_scope(s.sqlalchemy_url) as db:
        return Counter(j.state for j in db.query(Job).all())


def _drain(s: Settings, n_jobs: int, n_workers: int, tmp_path: Path) -> None:
    log = tmp_path / "runs.log"
    ids = _enqueue(s, n_jobs, log)
    workers = [_worker(s, "--exit-when-idle") for _ in range(n_workers)]
    for w in workers:
        assert w.wait(timeout=600) == 0
    lines = log.read_text().split()
    done = Counter(int(lines[i + 1]) for i in range(0, len(lines), 3) if lines[i] == "done")
    started = Counter(int(lines[i + 1]) for i in range(0, len(lines), 3) if lines[i] == "start")
    assert set(done) == set(ids)
    assert max(done.values()) == 1 and max(started.values()) == 1, "a job ran twice"
    assert _states(s) == Counter({"succeeded": n_jobs})


@pytest.mark.postgres
@pytest.mark.slow
def test_four_workers_on_postgres_drain_200_jobs_exactly_once(tmp_path: Path, pg_url: str) -> None:
    _drain(_settings(tmp_path, pg_url), 200, 4, tmp_path)


def test_two_workers_on_sqlite_drain_jobs_exactly_once(tmp_path: Path) -> None:
    _drain(_settings(tmp_path), 60, 2, tmp_path)


def _kill_mid_job(s: Settings, tmp_path: Path) -> None:
    log = tmp_path / "runs.log"
    (jid,) = _enqueue(s, 1, log, sleep=3.0)
    victim = _worker(s)
    deadline = time.monotonic() + 60
    while not (log.exists() and "start" in log.read_text()):
        assert time.monotonic() < deadline, "the job never started"
        time.sleep(0.05)
    os.kill(victim.pid, signal.SIGKILL)
    victim.wait()
    time.sleep(0.5)
    assert "done" not in log.read_text(), "the child must die with its worker"
    rescuer = _worker(s)
    try:
        deadline = time.monotonic() + 60
        while True:
            with session_scope(s.sqlalchemy_url) as db:
                job = db.get(Job, jid)
                assert job is not None
                state, attempts = job.state, job.attempts
            if state == "succeeded":
                break
            assert state in ("queued", "running"), (state, job.error)
            assert time.monotonic() < deadline, "the job was never finished"
            time.sleep(0.1)
    finally:
        rescuer.terminate()
        rescuer.wait(timeout=30)
    assert attempts == 2
    lines = log.read_text().splitlines()
    assert [ln.split()[0] for ln in lines] == ["start", "start", "done"]


@pytest.mark.postgres
def test_killed_worker_job_is_finished_by_another_postgres(tmp_path: Path, pg_url: str) -> None:
    _kill_mid_job(_settings(tmp_path, pg_url), tmp_path)


def test_killed_worker_job_is_finished_by_another_sqlite(tmp_path: Path) -> None:
    _kill_mid_job(_settings(tmp_path), tmp_path)
