"""Hostile files through the real API and the real worker: each fails in words, nothing else breaks.

Files the API can judge by their first bytes are refused at upload; the others become jobs that
a real `egocart worker` process fails with its own message, while a good video uploaded alongside
gets as far as it can without a localization model, and a bystander session stays as it was.
"""

from __future__ import annotations

import hashlib
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import func, select

from backend.core.settings import Settings
from backend.db.session import session_scope
from backend.jobs.models import Job
from backend.videos.models import Video
from tests.accounts.helpers import STORE_ID, admin_bearer, api, bearer
from tests.conftest import settings_env
from tests.security import hostile
from tests.support.written import write_session

# Refused at upload: (status, words in the message).
AT_UPLOAD = {
    "empty": (422, "the file is empty"),
    "text": (415, "text file"),
    "zip_bomb": (415, "ZIP archive"),
}
# Accepted (the first bytes look like a video), then failed by the worker's probe.
IN_WORKER = {
    "truncated": "could not be opened (damaged or truncated file?)",
    "no_video_stream": "the file has no video stream",
    "absurd_resolution": "resolution 16000x16000 is larger than the limit",
    "ten_hours": "the video claims 10.0 h, longer than the limit of 4.0 h",
    "unsupported_codec": "unsupported video codec 'ffv1'",
    # Too short to be a cart session: a one-frame video once became a "ready" session.
    "one_frame": "the video is too short to localize: 1 frame",
    # A claimed 10-hour mvhd is ignored: the sample table says 10 frames (1 s at 10 fps).
    "ten_hours_mp4": "the video is too short to localize: 10 frames (1.0 s",
}
NO_MODEL = "no localization model for this store"
# Harmless once probed: they reach the same point as a good video.
LIKE_GOOD: dict[str, str] = {}


def _bystander(settings: Settings) -> tuple[str, str]:
    """A ground-truth session already in the store; returns (id, sha256 of its file)."""
    sid = "gt-bystander"
    path = write_session(
        settings, sid, STORE_ID, 30, source="ground_truth", sigma_m=0.0, confidence=1.0
    )
    return sid, hashlib.sha256(path.read_bytes()).hexdigest()


def _upload(client: TestClient, path: Path, headers: dict[str, str]) -> Any:
    with open(path, "rb") as fh:
        return client.post(
            "/api/videos",
            files={"file": (path.name, fh, "video/mp4")},
            data={"store_id": STORE_ID},
            headers=headers,
        )


def _wait_ready(client: TestClient, sid: str, headers: dict[str, str]) -> dict[str, Any]:
    deadline = time.monotonic() + 30
    while True:
        s = client.get(f"/api/sessions/{sid}", headers=headers).json()
        if s["status"] == "ready" or time.monotonic() > deadline:
            return s  # type: ignore[no-any-return]
        time.sleep(0.1)


@pytest.mark.timeout(600)
def test_hostile_uploads_fail_clearly_and_harm_nothing(
    settings: Settings, users: dict[str, int], hostile_dir: Path
) -> None:
    files = {name: make(hostile_dir) for name, make in hostile.CORPUS.items()}
    files["good"] = hostile.good(hostile_dir)
    assert set(files) == {*AT_UPLOAD, *IN_WORKER, *LIKE_GOOD, "good"}
    bystander, bystander_sha = _bystander(settings)

    with api(settings) as client:
        admin = admin_bearer(client)
        up = bearer(client, admin, "uploader")
        before = _wait_ready(client, bystander, admin)
        assert before["status"] == "ready"
        points_before = client.get(f"/api/sessions/{bystander}/trajectory", headers=admin).json()

        jobs: dict[str, int] = {}
        sessions: dict[str, str] = {}
        for name, path in files.items():
            r = _upload(client, path, up)
            if name in AT_UPLOAD:
                status, words = AT_UPLOAD[name]
                assert r.status_code == status, (name, r.text)
                assert words in r.json()["detail"], (name, r.text)
                continue
            assert r.status_code == 201, (name, r.text)
            jobs[name] = r.json()["job"]["id"]
            sessions[name] = r.json()["session_id"]
        # Refused uploads leave no temp file and no row behind.
        assert list(settings.uploads_tmp_dir.iterdir()) == []
        with session_scope(settings.sqlalchemy_url) as db:
            assert db.execute(select(func.count()).select_from(Video)).scalar_one() == len(jobs)

        worker = subprocess.run(
            [sys.executable, "-m", "backend.cli", "worker", "--exit-when-idle"],
            env=settings_env(settings),
            capture_output=True,
            text=True,
            timeout=540,
        )
        assert worker.returncode == 0, worker.stderr[-3000:]

        outcomes = {
            name: client.get(f"/api/jobs/{jid}", headers=up).json() for name, jid in jobs.items()
        }
        log = worker.stderr[-4000:]
        for name, words in IN_WORKER.items():
            job = outcomes[name]
            # A job still queued here was requeued after a crash: the worker log says why.
            assert job["state"] == "failed", (name, job, log)
            assert words in job["error"], (name, job["error"])
            assert NO_MODEL not in job["error"], name
        for name in ("good", *LIKE_GOOD):
            job = outcomes[name]
            assert job["state"] == "failed" and NO_MODEL in job["error"], (name, job, log)
            assert "decoded fine" in job["error"], (name, job["error"])
        for name, words in LIKE_GOOD.items():
            assert words in outcomes[name]["error"], (name, outcomes[name]["error"])
        for name, sid in sessions.items():
            s = client.get(f"/api/sessions/{sid}", headers=up).json()
            assert s["status"] == "failed" and s["error"] == outcomes[name]["error"], name

        # Every failure was final on the first try: no crash, no retry loop.
        with session_scope(settings.sqlalchemy_url) as db:
            attempts = dict(db.execute(select(Job.id, Job.attempts)).all())
        assert all(attempts[j] == 1 for j in jobs.values()), attempts

        # The bystander is untouched: row, file and analytics points.
        after = client.get(f"/api/sessions/{bystander}", headers=admin).json()
        assert after == before
        assert (
            client.get(f"/api/sessions/{bystander}/trajectory", headers=admin).json()
            == points_before
        )
        gt = settings.trajectories_dir / f"{bystander}.parquet"
        assert hashlib.sha256(gt.read_bytes()).hexdigest() == bystander_sha
        # Only the bystander's trajectory exists; nothing half-written; no temp file left.
        assert sorted(p.name for p in settings.trajectories_dir.rglob("*") if p.is_file()) == [
            f"{bystander}.parquet"
        ]
        assert list(settings.uploads_tmp_dir.iterdir()) == []
        # Stored videos: generated names (sha256), outside the web root, exactly the accepted ones.
        with session_scope(settings.sqlalchemy_url) as db:
            stored = {v.storage_path for v in db.execute(select(Video)).scalars()}
        on_disk = {str(p.relative_to(settings.data_dir)) for p in settings.videos_dir.iterdir()}
        assert on_disk == stored and len(stored) == len(jobs)
        for rel in stored:
            assert rel is not None
            p = settings.data_dir / rel
            assert p.stem == hashlib.sha256(p.read_bytes()).hexdigest()
            # No URL serves the raw file: not the app's static route, not the API.
            for url in (f"/{rel}", f"/{p.name}", f"/assets/../{rel}"):
                assert client.get(url).content != p.read_bytes(), url
        assert client.get("/api/health").json()["status"] == "ok"


def test_upload_size_limit_is_configurable(
    settings: Settings, users: dict[str, int], tmp_path: Path
) -> None:
    small = settings.model_copy(update={"upload_max_bytes": 4096})
    big = hostile.good(tmp_path)
    assert big.stat().st_size > 4096
    with api(small) as client:
        up = bearer(client, admin_bearer(client), "uploader")
        r = _upload(client, big, up)
        assert r.status_code == 413 and "upload limit of 4096 bytes" in r.json()["detail"]
        assert list(small.uploads_tmp_dir.iterdir()) == []
        assert client.get("/api/videos", headers=up).json() == []
