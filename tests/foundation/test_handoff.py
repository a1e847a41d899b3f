"""Workers hand trajectories to the API through Parquet; readers never see a partial session."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from datetime import UTC, datetime
from pathlib import Path

from fastapi.testclient import TestClient

from backend.accounts.models import Role
from backend.accounts.service import create_user
from backend.api.main import create_app
from backend.db.migrate import upgrade
from backend.db.session import session_scope
from backend.domain.spec import StoreSpec
from backend.jobs import queue as q
from backend.sessions.models import CartSession
from backend.stores.service import upsert_store
from tests.api.test_upload_flow import STORE
from tests.conftest import make_settings, settings_env
from tests.support.auth import ADMIN, login_admin

POINTS = 4000


def _setup(tmp_path: Path, n_sessions: int):  # type: ignore[no-untyped-def]
    s = make_settings(
        tmp_path / "data", job_handlers="trajectory=tests.support.jobs:write_trajectory"
    )
    upgrade(s.sqlalchemy_url)
    with session_scope(s.sqlalchemy_url) as db:
        upsert_store(
            db, spec=StoreSpec.model_validate(STORE), stores_root=s.stores_dir, source_dir=None
        )
        for i in range(n_sessions):
            sid = f"s{i:03d}"
            db.add(
                CartSession(
                    id=sid, store_id="corner", start_ts=datetime(2026, 12, 1, 9, tzinfo=UTC)
                )
            )
            q.enqueue(
                db,
                kind="trajectory",
                session_id=sid,
                payload={"n": POINTS, "session_id": sid, "store_id": "corner"},
            )
    return s


def _serve(s):  # type: ignore[no-untyped-def]
    """The real API process on a free port."""
    import socket

    import httpx

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    proc = subprocess.Popen(
        [sys.executable, "-m", "backend.cli", "serve", "--port", str(port)],
        env=settings_env(s),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while True:
        try:
            if httpx.get(url + "/api/health", timeout=2).status_code == 200:
                return proc, url
        except httpx.HTTPError:
            pass
        assert time.monotonic() < deadline, "the API did not start"
        time.sleep(0.2)


def test_reads_during_ingest_never_see_partial_sessions(tmp_path: Path) -> None:
    import httpx

    s = _setup(tmp_path, 16)
    errors: list[str] = []
    seen_ready: set[str] = set()
    stop = threading.Event()
    with session_scope(s.sqlalchemy_url) as db:
        create_user(db, username=ADMIN[0], password=ADMIN[1], role=Role.admin)
    server, url = _serve(s)
    try:

        def reader() -> None:
            with httpx.Client(base_url=url, timeout=30) as client:
                r = client.post(
                    "/api/auth/login",
                    json={"username": ADMIN[0], "password": ADMIN[1]},
                )
                assert r.status_code == 200, r.text
                while not stop.is_set():
                    listing = client.get("/api/sessions", params={"limit": 100})
                    if listing.status_code != 200:
                        errors.append(f"list {listing.status_code} {listing.text[:200]}")
                        time.sleep(0.1)
                        continue
                    for sess in listing.json():
                        if sess["status"] != "ready":
                            continue
                        r = client.get(f"/api/sessions/{sess['id']}/trajectory")
                        if r.status_code != 200:
                            errors.append(f"{sess['id']}: {r.status_code} {r.text[:200]}")
                        elif r.json()["n"] != POINTS:
                            errors.append(f"{sess['id']}: partial, {r.json()['n']} points")
                        else:
                            seen_ready.add(sess["id"])
                    h = client.get("/api/health")
                    if h.status_code != 200:
                        errors.append(f"health {h.status_code}")

        readers = [threading.Thread(target=reader) for _ in range(3)]
        for t in readers:
            t.start()
        workers = [
            subprocess.Popen(
                [sys.executable, "-m", "backend.cli", "worker", "--exit-when-idle"],
                env=settings_env(s),
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
            for _ in range(2)
        ]
        for w in workers:
            assert w.wait(timeout=300) == 0
        deadline = time.monotonic() + 60
        statuses: set[str] = set()
        with httpx.Client(base_url=url, timeout=30) as client:
            client.post(
                "/api/auth/login",
                json={"username": ADMIN[0], "password": ADMIN[1]},
            )
            while time.monotonic() < deadline:
                statuses = {
                    x["status"] for x in client.get("/api/sessions", params={"limit": 100}).json()
                }
                if statuses == {"ready"}:
                    break
                time.sleep(0.2)
            time.sleep(0.5)
            stop.set()
            for t in readers:
                t.join(timeout=60)
            assert errors == []
            assert statuses == {"ready"}
            assert client.get("/api/health").json()["analytics_points"] == 16 * POINTS
        assert seen_ready, "readers should have read sessions while others were still ingesting"
    finally:
        stop.set()
        server.terminate()
        server.wait(timeout=30)


def test_reingesting_a_session_replaces_it(tmp_path: Path) -> None:
    s = _setup(tmp_path, 1)
    env = settings_env(s)
    with TestClient(create_app(s)) as client:
        client.headers.update(login_admin(client, s))
        subprocess.run(
            [sys.executable, "-m", "backend.cli", "worker", "--exit-when-idle"], env=env, check=True
        )
        client.app.state.ingest.run_once()  # type: ignore[attr-defined]
        first = client.get("/api/sessions/s000/trajectory").json()
        assert first["n"] == POINTS and first["x"][0] == 1.0
        with session_scope(s.sqlalchemy_url) as db:
            q.enqueue(
                db,
                kind="trajectory",
                session_id="s000",
                payload={"n": 900, "session_id": "s000", "store_id": "corner", "offset": 10.0},
            )
        subprocess.run(
            [sys.executable, "-m", "backend.cli", "worker", "--exit-when-idle"], env=env, check=True
        )
        client.app.state.ingest.run_once()  # type: ignore[attr-defined]
        second = client.get("/api/sessions/s000/trajectory").json()
        assert second["n"] == 900 and second["x"][0] == 11.0
        assert client.get("/api/health").json()["analytics_points"] == 900
        csv_text = client.get("/api/sessions/s000/trajectory.csv").text
        lines = csv_text.strip().splitlines()
        assert lines[0].startswith("session_id,store_id,frame_index,t,ts,x,y")
        assert len(lines) == 901
        assert "2026-12-01T09:00:00+00:00" in lines[1]
