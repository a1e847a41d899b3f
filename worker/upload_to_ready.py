"""Upload to ready through the product's own processes: the time a user waits for a session.

`egocart bench throughput` times the localize job function in its own process. What a staff
member waits for is longer: the upload over HTTP, the worker noticing the job (it polls), the job
child's start, the job, and the API's ingest loop loading the trajectory into DuckDB (it polls
too). Here a real `egocart serve` and a real `egocart worker` run on a scratch data dir, with the
product's default poll intervals; an uploader signs in, uploads each video as the browser does
(multipart POST /api/videos) and polls its session until it is ready. Per video: upload (the
POST), waiting for the worker (the POST's answer -> the job's started_at), the job (started_at ->
finished_at) and ingest (finished_at -> the session seen ready), from one clock (this machine's).
The ingest can load a trajectory before the worker has recorded its job's end (the job's part
then ends when the session was seen ready), and the worker can claim a job before the POST's
answer arrives (the job's part then starts at that answer): no part is ever negative.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import click

PARTS = ("upload", "waiting for the worker", "job", "ingest")
DONE = ("ready", "needs_review", "failed")
POLL_S = 0.1  # how often the bench looks at the session (adds at most this to "ingest")


@dataclass
class UploadTiming:
    video: str
    size: str
    video_s: float
    status: str
    total_s: float  # POST started -> the session seen in a final state
    parts: dict[str, float]

    @property
    def per_minute(self) -> float:
        return self.total_s / (self.video_s / 60.0)


def product_env(settings: Any) -> dict[str, str]:
    """The environment of the product's processes on a scratch data dir (SQLite there)."""
    env = dict(os.environ)
    env.update(
        {
            "EGOCART_DATA_DIR": str(settings.data_dir),
            "DATABASE_URL": "",
            "EGOCART_KEEP_RAW_VIDEOS_DAYS": "1",
        }
    )
    return env


@contextlib.contextmanager
def product(settings: Any) -> Iterator[str]:
    """`egocart serve` and `egocart worker` on the scratch data dir; yields the API's URL."""
    import httpx

    from backend.core.processes import stop_processes
    from backend.loadtest.bench import _free_port

    port = _free_port()
    cli = [sys.executable, "-m", "backend.cli"]
    env = product_env(settings)
    log = open(settings.data_dir / "product.log", "ab")  # noqa: SIM115  (closed below)
    procs = [
        subprocess.Popen(
            [*cli, "serve", "--no-migrate", "--port", str(port)], env=env, stdout=log, stderr=log
        ),
        subprocess.Popen([*cli, "worker"], env=env, stdout=log, stderr=log),
    ]
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 90
        while True:
            if any(p.poll() is not None for p in procs):
                raise click.ClickException(f"the API or worker exited; see {log.name}")
            try:
                if httpx.get(url + "/api/health", timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline:
                raise click.ClickException("the API did not answer within 90 s")
            time.sleep(0.2)
        yield url
    finally:
        stop_processes(procs)
        log.close()


def signed_in_uploader(settings: Any, url: str) -> Any:
    """An httpx client signed in as a new uploader of the scratch data dir."""
    import httpx

    from backend.accounts.models import Role
    from backend.accounts.service import create_user
    from backend.db.session import session_scope

    name, password = f"bench-{secrets.token_hex(4)}", secrets.token_urlsafe(18)
    with session_scope(settings.sqlalchemy_url) as db:
        create_user(db, username=name, password=password, role=Role.uploader)
    client = httpx.Client(base_url=url, timeout=120)
    r = client.post("/api/auth/login", json={"username": name, "password": password})
    if r.status_code != 200:
        raise click.ClickException(f"sign-in failed: {r.status_code} {r.text[:200]}")
    client.headers["X-CSRF-Token"] = r.json().get("csrf_token", "")
    return client


def _job_times(settings: Any, session_id: str, wait_s: float = 30.0) -> tuple[float, float]:
    """(started, finished) of the session's localize job, as Unix times.

    The session can be ready before its job is: the API's ingest loop may load the trajectory
    the job child wrote before the worker has recorded the job's end, so this waits for it."""
    from sqlalchemy import select

    from backend.db.session import session_scope
    from backend.jobs.models import Job

    deadline = time.monotonic() + wait_s
    while True:
        with session_scope(settings.sqlalchemy_url, writes=False) as db:
            job = db.execute(
                select(Job).where(Job.session_id == session_id).order_by(Job.id.desc())
            ).scalar_one()
            started, finished = job.started_at, job.finished_at
        if started is not None and finished is not None:
            return _unix(started), _unix(finished)
        if time.monotonic() > deadline:
            raise click.ClickException(f"session {session_id}: its job has no end time")
        time.sleep(POLL_S)


def _unix(ts: datetime) -> float:
    return (ts.replace(tzinfo=UTC) if ts.tzinfo is None else ts).timestamp()


def upload_and_wait(
    client: Any, settings: Any, slug: str, path: Path, size: str, video_s: float
) -> UploadTiming:
    """Upload one video as the browser does and wait until its session is final."""
    t0 = time.time()
    with path.open("rb") as fh:
        r = client.post(
            "/api/videos", data={"store_id": slug}, files={"file": (path.name, fh, "video/mp4")}
        )
    posted = time.time()
    if r.status_code != 201:
        raise click.ClickException(f"upload of {path.name}: {r.status_code} {r.text[:300]}")
    sid = r.json()["session_id"]
    deadline = posted + max(300.0, 20 * video_s)
    while True:
        session = client.get(f"/api/sessions/{sid}").json()
        status = session["status"]
        if status in DONE:
            seen = time.time()
            break
        if time.time() > deadline:
            raise click.ClickException(
                f"{path.name}: still {status!r} after {deadline - posted:.0f} s"
            )
        time.sleep(POLL_S)
    if status == "failed":
        raise click.ClickException(f"{path.name}: the session failed: {session.get('error')}")
    started, finished = _job_times(settings, sid)
    # the worker may claim the job before the POST's answer arrives, and the ingest may beat
    # the worker's record of the job's end: the job's part is clamped to [posted, seen]
    begin = min(max(started, posted), seen)
    end = max(min(finished, seen), begin)
    parts = {
        "upload": posted - t0,
        "waiting for the worker": begin - posted,
        "job": end - begin,
        "ingest": seen - end,
    }
    return UploadTiming(path.name, size, video_s, status, seen - t0, parts)


def run_through_api(
    settings: Any,
    slug: str,
    videos: list[tuple[Path, str, float]],
    warm_up: tuple[Path, str, float],
    hog: Any = None,
) -> list[UploadTiming]:
    """Every video uploaded in turn through a real API and worker; `hog()` (a context manager)
    runs beside the timed uploads when given. One untimed upload first (the worker's fork server
    and the API's first DuckDB write)."""
    out: list[UploadTiming] = []
    with product(settings) as url:
        client = signed_in_uploader(settings, url)
        try:
            upload_and_wait(client, settings, slug, *warm_up)
            with hog() if hog is not None else contextlib.nullcontext():
                for path, size, video_s in videos:
                    out.append(upload_and_wait(client, settings, slug, path, size, video_s))
        finally:
            client.close()
    return out


def summary(rows: list[UploadTiming]) -> dict[str, Any]:
    minutes = sum(r.video_s for r in rows) / 60.0
    total = sum(r.total_s for r in rows)
    return {
        "videos": len(rows),
        "video_minutes": minutes,
        "total_s": total,
        "s_per_video_minute": total / minutes,
        "realtime_factor": minutes * 60.0 / total,
        "parts_s_per_video_minute": {p: sum(r.parts[p] for r in rows) / minutes for p in PARTS},
        "worst_s_per_video_minute": max(r.per_minute for r in rows),
        "statuses": sorted({r.status for r in rows}),
    }
