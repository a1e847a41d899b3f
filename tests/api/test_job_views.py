"""An uploader recognises each job by its file and store, and sees where it waits in line."""

from __future__ import annotations

from datetime import timedelta
from pathlib import Path

from fastapi.testclient import TestClient

from backend.core.settings import Settings
from backend.db.base import utcnow
from backend.db.session import session_scope
from backend.jobs.models import Job
from backend.stores.service import upsert_store
from backend.stores.spec import StoreSpec
from tests.api.test_upload_flow import STORE, _upload
from tests.api.test_upload_flow import client as client
from tests.api.test_upload_flow import store as store
from tests.support.videos import write_video


def test_jobs_carry_file_store_size_queue_position_and_an_estimate(
    client: TestClient, settings: Settings, tmp_path: Path
) -> None:
    with session_scope(settings.sqlalchemy_url) as db:
        other = {**STORE, "slug": "high-street", "name": "High Street"}
        upsert_store(
            db,
            spec=StoreSpec.model_validate(other),
            stores_root=settings.stores_dir,
            source_dir=None,
        )
    first = write_video(tmp_path / "monday-aisles.mp4", frames=12)
    second = write_video(tmp_path / "tuesday.mp4", frames=16)
    a = _upload(client, first).json()["job"]
    b = _upload(client, second).json()["job"]
    assert (a["file_name"], a["size_bytes"]) == ("monday-aisles.mp4", first.stat().st_size)
    assert a["store_name"] == "Corner shop"
    assert (a["queue_position"], b["queue_position"]) == (1, 2)
    assert a["estimate_s"] is None, "no job has finished yet: no estimate is made up"

    # two earlier localizations took 40 s and 60 s: the median is 50 s per job
    with session_scope(settings.sqlalchemy_url) as db:
        now = utcnow()
        for run_s in (40, 60):
            db.add(
                Job(
                    kind="localize",
                    state="succeeded",
                    started_at=now - timedelta(seconds=run_s + 5),
                    finished_at=now - timedelta(seconds=5),
                    run_after=now - timedelta(hours=1),
                )
            )
    jobs = {j["id"]: j for j in client.get("/api/jobs").json()}
    assert jobs[a["id"]]["estimate_s"] == 50.0
    assert jobs[b["id"]]["estimate_s"] == 100.0, "it waits for the one ahead, then runs"
    assert client.get(f"/api/jobs/{b['id']}").json()["queue_position"] == 2

    # the same file for another store is explained, not silently merged
    again = _upload(client, first, store_id="high-street")
    assert again.status_code == 200 and again.json()["created"] is False
    note = again.json()["note"]
    assert "monday-aisles.mp4" in note and "'corner'" in note and "'high-street'" in note
