"""Kill the worker at each stage of a localize job, and the API mid-ingest and mid-upload:
after a restart every job ends succeeded or failed, no session is duplicated or partial, and
the analytics tables equal those of a clean run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import duckdb
import httpx
import pytest

from backend.analytics.db import AnalyticsDB
from backend.core.settings import Settings
from backend.db.session import session_scope
from backend.jobs.models import Job
from backend.sessions.models import CartSession
from backend.videos.models import Video
from tests.browser.stack import (
    demo_model_dir,
    demo_store_dir,
    free_port,
    prepare_data_dir,
    register_model,
)
from tests.conftest import REPO, settings_env

pytestmark = pytest.mark.slow
ADMIN = ("admin", "demo-admin-pass")


@pytest.fixture(scope="module")
def tiny() -> tuple[Path, Path]:
    store = demo_store_dir()
    model = demo_model_dir(store)
    assert model is not None, "the tiny demo model could not be trained"
    return store, model


def _env(settings: Settings, fault: str = "") -> dict[str, str]:
    env = settings_env(settings)
    env.pop("EGOCART_JOB_HANDLERS", None)
    env["EGOCART_SAMPLE_FPS"] = "2"
    env["EGOCART_KEEP_RAW_VIDEOS_DAYS"] = "30"
    env["EGOCART_FAULT_AT"] = fault
    return env


class Api:
    def __init__(self, settings: Settings, fault: str = "") -> None:
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "backend.cli", "serve", "--port", str(self.port)],
            env=_env(settings, fault),
            cwd=REPO,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        deadline = time.monotonic() + 60
        while True:
            try:
                if httpx.get(self.url + "/api/health", timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            assert self.proc.poll() is None and time.monotonic() < deadline, "the API did not start"
            time.sleep(0.2)
        self.client = httpx.Client(base_url=self.url, timeout=60)
        r = self.client.post("/api/auth/login", json={"username": ADMIN[0], "password": ADMIN[1]})
        assert r.status_code == 200, r.text
        self.client.headers["X-CSRF-Token"] = r.json()["csrf_token"]

    def upload(self, video: Path) -> dict[str, Any]:
        # The recorded time fixes the session's timestamps, so runs are comparable row for row.
        start = json.loads((video.parent / "meta.json").read_text())["start_ts"]
        with open(video, "rb") as fh:
            r = self.client.post(
                "/api/videos",
                files={"file": (video.name, fh, "video/mp4")},
                data={"store_id": "demo", "recorded_at": start},
            )
        assert r.status_code in (200, 201), r.text
        return r.json()  # type: ignore[no-any-return]

    def stop(self, *, kill: bool = False) -> None:
        self.client.close()
        if kill:
            os.kill(self.proc.pid, signal.SIGKILL)
        else:
            self.proc.terminate()
        self.proc.wait(timeout=30)


def _worker(
    settings: Settings, fault: str = "", *, exit_when_idle: bool = False
) -> subprocess.Popen[bytes]:
    args = ["worker", "--exit-when-idle"] if exit_when_idle else ["worker"]
    # each worker's log is kept, so that a job that took an unexpected attempt says why (CI,
    # 2026-12-20: the [written] case once ended with 3 attempts instead of 2, and no log)
    logs = settings.data_dir / "logs"
    logs.mkdir(exist_ok=True)
    with (logs / f"worker-{len(list(logs.glob('worker-*.log')))}.log").open("wb") as out:
        return subprocess.Popen(
            [sys.executable, "-m", "backend.cli", *args],
            env=_env(settings, fault),
            cwd=REPO,
            stdout=out,
            stderr=subprocess.STDOUT,
        )


def _worker_logs(settings: Settings) -> str:
    """The end of every worker's log, for an assertion's message."""
    return "\n".join(
        f"--- {f.name}\n{f.read_text(errors='replace')[-4000:]}"
        for f in sorted((settings.data_dir / "logs").glob("worker-*.log"))
    )


def _wait(pred, timeout: float = 240, what: str = "") -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout
    while not pred():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.2)


def _job_state(settings: Settings, job_id: int) -> tuple[str, int, str | None]:
    with session_scope(settings.sqlalchemy_url, writes=False) as db:
        job = db.get(Job, job_id)
        assert job is not None
        return job.state, job.attempts, job.error


def _session_status(settings: Settings, sid: str) -> str:
    with session_scope(settings.sqlalchemy_url, writes=False) as db:
        s = db.get(CartSession, sid)
        return s.status if s else "missing"


def _analytics_rows(settings: Settings, sid: str) -> dict[str, list[tuple[Any, ...]]]:
    """Every analytics table's rows for the session (API stopped, so DuckDB is free)."""
    con = duckdb.connect(str(settings.duckdb_path), read_only=True)
    try:
        out = {}
        for table in AnalyticsDB.session_tables:
            cols = [
                c[0] for c in con.execute(f"DESCRIBE {table}").fetchall() if c[0] != "ingested_at"
            ]
            rows = con.execute(
                f"SELECT {', '.join(cols)} FROM {table} WHERE session_id = ? ORDER BY ALL", [sid]
            ).fetchall()
            # Parallel aggregation may sum floats in another order: equal to 1e-6, not bitwise.
            out[table] = [
                tuple(round(v, 6) if isinstance(v, float) else v for v in r) for r in rows
            ]
        out["_sessions"] = con.execute(
            "SELECT session_id, count(*) FROM points GROUP BY 1 ORDER BY 1"
        ).fetchall()
        return out
    finally:
        con.close()


def _fresh(tmp_path: Path, name: str, tiny: tuple[Path, Path]) -> Settings:
    store, model = tiny
    settings = prepare_data_dir(tmp_path / name / "data", store, simulated=0)
    register_model(settings, model)
    return settings


def _session_video(tiny: tuple[Path, Path]) -> Path:
    return sorted((tiny[0] / "sessions").glob("*/video.mp4"))[0]


@pytest.fixture(scope="module")
def clean_run(
    tmp_path_factory: pytest.TempPathFactory, tiny: tuple[Path, Path]
) -> dict[str, list[tuple[Any, ...]]]:
    settings = _fresh(tmp_path_factory.mktemp("clean"), "c", tiny)
    api = Api(settings)
    body = api.upload(_session_video(tiny))
    w = _worker(settings, exit_when_idle=True)
    assert w.wait(timeout=300) == 0
    sid = body["session_id"]
    _wait(lambda: _session_status(settings, sid) == "ready", what="clean ingest")
    api.stop()
    rows = _analytics_rows(settings, sid)
    assert rows["points"], "the clean run localized nothing"
    return rows


@pytest.mark.parametrize(
    "stage", ["probe", "decode", "infer", "smooth", "frames", "write", "written"]
)
def test_worker_killed_at_a_stage_then_the_job_finishes_once(
    stage: str, tmp_path: Path, tiny: tuple[Path, Path], clean_run: dict[str, list[tuple[Any, ...]]]
) -> None:
    settings = _fresh(tmp_path, stage, tiny)
    api = Api(settings)
    body = api.upload(_session_video(tiny))
    job_id, sid = body["job"]["id"], body["session_id"]
    doomed = _worker(settings, fault=stage)
    assert doomed.wait(timeout=300) == -signal.SIGKILL, "the worker should have died at the stage"
    assert _job_state(settings, job_id)[0] == "running", (
        "a dead worker's job keeps its lease until expiry"
    )
    rescuer = _worker(settings)
    try:
        _wait(
            lambda: _job_state(settings, job_id)[0] in ("succeeded", "failed"),
            what="the job to end",
        )
        state, attempts, error = _job_state(settings, job_id)
        assert (state, attempts) == ("succeeded", 2), f"{error}\n{_worker_logs(settings)}"
        _wait(lambda: _session_status(settings, sid) == "ready", what="ingest")
    finally:
        rescuer.terminate()
        rescuer.wait(timeout=30)
        api.stop()
    with session_scope(settings.sqlalchemy_url, writes=False) as db:
        assert db.query(CartSession).count() == 1
        assert db.query(Video).count() == 1
    assert _analytics_rows(settings, sid) == clean_run


def test_api_killed_mid_ingest_then_ingest_completes(
    tmp_path: Path, tiny: tuple[Path, Path], clean_run: dict[str, list[tuple[Any, ...]]]
) -> None:
    settings = _fresh(tmp_path, "ingest", tiny)
    api = Api(settings, fault="ingest")
    body = api.upload(_session_video(tiny))
    sid = body["session_id"]
    w = _worker(settings, exit_when_idle=True)
    assert w.wait(timeout=300) == 0
    assert api.proc.wait(timeout=60) == -signal.SIGKILL, (
        "the API should die inside the ingest transaction"
    )
    assert _session_status(settings, sid) == "written"
    con = duckdb.connect(str(settings.duckdb_path), read_only=True)
    assert con.execute("SELECT count(*) FROM points").fetchone() == (0,), (
        "nothing partial was committed"
    )
    con.close()
    api2 = Api(settings)
    _wait(lambda: _session_status(settings, sid) == "ready", what="ingest after restart")
    api2.stop()
    assert _analytics_rows(settings, sid) == clean_run


def test_api_killed_during_an_upload_loses_nothing(tmp_path: Path, tiny: tuple[Path, Path]) -> None:
    settings = _fresh(tmp_path, "upload", tiny)
    api = Api(settings)
    video = _session_video(tiny).read_bytes()
    boundary = "crashboundary"
    head = (
        f'--{boundary}\r\nContent-Disposition: form-data; name="store_id"\r\n\r\ndemo\r\n'
        f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="v.mp4"\r\n'
        "Content-Type: video/mp4\r\n\r\n"
    ).encode()

    def body():  # type: ignore[no-untyped-def]
        yield head
        yield video[: len(video) // 2]
        time.sleep(1.0)
        os.kill(api.proc.pid, signal.SIGKILL)  # the API dies with half the file received
        time.sleep(1.0)
        yield video[len(video) // 2 :]

    with pytest.raises(httpx.HTTPError):
        api.client.post(
            "/api/videos",
            content=body(),
            headers={"Content-Type": f"multipart/form-data; boundary={boundary}"},
        )
    api.proc.wait(timeout=30)
    assert list(settings.uploads_tmp_dir.glob("*.part")), "the cut-off upload left its temp file"
    api2 = Api(settings)
    try:
        assert list(settings.uploads_tmp_dir.glob("*.part")) == [], (
            "start-up removes interrupted uploads"
        )
        assert api2.client.get("/api/videos").json() == []
        again = api2.upload(_session_video(tiny))
        assert again["created"] is True
        assert len(api2.client.get("/api/videos").json()) == 1
    finally:
        api2.stop()
