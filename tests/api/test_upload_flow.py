"""Staff upload a video; the worker takes the job and, with no model yet, fails it in words."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from backend.api.main import create_app
from backend.core.settings import Settings
from backend.db.session import session_scope
from backend.domain.spec import StoreSpec
from backend.stores.service import upsert_store
from tests.conftest import settings_env
from tests.support.auth import login_admin
from tests.support.videos import write_video

STORE = {
    "slug": "corner",
    "name": "Corner shop",
    "width_m": 10.0,
    "height_m": 8.0,
    "zones": [
        {
            "id": 0,
            "name": "Aisle 1",
            "department": "bakery",
            "color": "#aa3377",
            "polygon": [[0, 0], [5, 0], [5, 8], [0, 8]],
        },
        {
            "id": 1,
            "name": "Aisle 2",
            "department": "dairy",
            "color": "#4477aa",
            "polygon": [[5, 0], [10, 0], [10, 8], [5, 8]],
        },
    ],
}


@pytest.fixture
def store(settings: Settings) -> str:
    with session_scope(settings.sqlalchemy_url) as db:
        upsert_store(
            db,
            spec=StoreSpec.model_validate(STORE),
            stores_root=settings.stores_dir,
            source_dir=None,
        )
    return "corner"


@pytest.fixture
def client(settings: Settings, store: str):  # type: ignore[no-untyped-def]
    with TestClient(create_app(settings)) as c:
        c.headers.update(login_admin(c, settings))
        yield c


def _upload(client: TestClient, path: Path, store_id: str = "corner", **fields: str):  # type: ignore[no-untyped-def]
    with open(path, "rb") as fh:
        return client.post(
            "/api/videos",
            files={"file": (path.name, fh, "video/mp4")},
            data={"store_id": store_id, **fields},
        )


def test_upload_streams_to_disk_with_checksum_and_dedupes(
    client: TestClient, settings: Settings, tmp_path: Path
) -> None:
    video = write_video(tmp_path / "aisle.mp4", frames=20)
    first = _upload(client, video, recorded_at="2026-12-01T10:30:00Z")
    assert first.status_code == 201, first.text
    body = first.json()
    digest = hashlib.sha256(video.read_bytes()).hexdigest()
    assert body["created"] is True
    assert body["video"]["sha256"] == digest
    assert body["video"]["size_bytes"] == video.stat().st_size
    assert body["video"]["recorded_at"].startswith("2026-12-01T10:30:00")
    assert body["job"]["state"] == "queued" and body["job"]["kind"] == "localize"
    stored = settings.videos_dir / f"{digest}.mp4"
    assert stored.read_bytes() == video.read_bytes()
    assert list(settings.uploads_tmp_dir.iterdir()) == []

    again = _upload(client, video)
    assert again.status_code == 200
    assert again.json()["created"] is False
    assert again.json()["video"]["id"] == body["video"]["id"]
    assert len(client.get("/api/videos").json()) == 1
    assert len(client.get("/api/jobs").json()) == 1
    # the session list and page name the file it came from, with its size
    listed = client.get("/api/sessions").json()
    assert [(x["file_name"], x["file_size_bytes"]) for x in listed] == [
        ("aisle.mp4", video.stat().st_size)
    ]
    one = client.get(f"/api/sessions/{listed[0]['id']}").json()
    assert one["file_name"] == "aisle.mp4"


def test_upload_rejections_are_clear_and_leave_nothing(
    client: TestClient, settings: Settings, tmp_path: Path
) -> None:
    text = tmp_path / "notes.mp4"
    text.write_text("shopping list: milk, bread\n")
    r = _upload(client, text)
    assert r.status_code == 415
    assert "text file" in r.json()["detail"]
    video = write_video(tmp_path / "v.mp4", frames=5)
    r = _upload(client, video, store_id="nowhere")
    assert r.status_code == 404 and "no store" in r.json()["detail"]
    r = client.post("/api/videos", data={"store_id": "corner"})
    assert r.status_code in (415, 400)
    assert list(settings.videos_dir.iterdir()) == []
    assert list(settings.uploads_tmp_dir.iterdir()) == []
    assert client.get("/api/videos").json() == []


def test_upload_over_the_size_limit_is_refused(
    settings: Settings, store: str, tmp_path: Path
) -> None:
    small = settings.model_copy(update={"upload_max_bytes": 10_000})
    video = write_video(tmp_path / "big.mp4", frames=60, size=(320, 240))
    assert video.stat().st_size > 10_000
    with TestClient(create_app(small)) as c:
        c.headers.update(login_admin(c, small))
        r = _upload(c, video)
    assert r.status_code == 413
    assert "upload limit" in r.json()["detail"]
    assert list(settings.uploads_tmp_dir.iterdir()) == []


def test_worker_probes_decodes_then_fails_without_a_model(
    client: TestClient, settings: Settings, tmp_path: Path
) -> None:
    video = write_video(tmp_path / "session.mp4", frames=40, fps=10)
    job_id = _upload(client, video).json()["job"]["id"]
    subprocess.run(
        [sys.executable, "-m", "backend.cli", "worker", "--exit-when-idle"],
        env=settings_env(settings),
        check=True,
        timeout=300,
    )
    job = client.get(f"/api/jobs/{job_id}").json()
    assert job["state"] == "failed"
    assert job["attempts"] == 1, "a missing model is not worth retrying"
    assert "no localization model for this store" in job["error"]
    assert "12 sampled frames" in job["error"]  # 40 frames at 10 fps, sampled at 3 fps
    vid = client.get(f"/api/videos/{job['video_id']}").json()
    assert (vid["codec"], vid["width"], vid["height"], vid["fps"]) == ("mpeg4", 160, 120, 10.0)
    assert vid["duration_s"] == pytest.approx(4.0)
    session = client.get(f"/api/sessions/{job['session_id']}").json()
    assert session["status"] == "failed"
    assert "no localization model" in session["error"]
    assert client.get(f"/api/sessions/{job['session_id']}/trajectory").status_code == 409


def test_health_and_docs(client: TestClient) -> None:
    h = client.get("/api/health").json()
    assert h["status"] == "ok" and h["database"] == "sqlite"
    assert client.get("/api/openapi.json").json()["info"]["title"] == "EgoCart Analytics"
    assert client.get("/api/docs").status_code == 200
    assert "EgoCart" in client.get("/").text
