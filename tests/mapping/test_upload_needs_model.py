"""An admin uploads a shopper video to a store that has no model yet: refused up front, in words,
with nothing stored or queued; once a model is active the same upload is accepted."""

from __future__ import annotations

from pathlib import Path

from fastapi.testclient import TestClient
from sqlalchemy import func, select

from backend.api.main import create_app
from backend.db.migrate import upgrade
from backend.db.session import session_scope
from backend.jobs.models import Job
from backend.modelversions.service import register_model_version
from backend.stores.service import upsert_store
from backend.stores.spec import StoreSpec
from tests.api.test_upload_flow import STORE
from tests.conftest import make_settings
from tests.support.auth import login_admin
from tests.support.videos import write_video


def test_upload_for_a_store_without_a_model_is_refused_up_front(tmp_path: Path) -> None:
    settings = make_settings(tmp_path / "data", upload_requires_model=True)
    upgrade(settings.sqlalchemy_url)
    with session_scope(settings.sqlalchemy_url) as db:
        upsert_store(
            db,
            spec=StoreSpec.model_validate(STORE),
            stores_root=settings.stores_dir,
            source_dir=None,
        )
    video = write_video(tmp_path / "v.mp4", frames=5)
    with TestClient(create_app(settings)) as client:
        client.headers.update(login_admin(client, settings))

        def upload():  # type: ignore[no-untyped-def]
            with open(video, "rb") as fh:
                return client.post(
                    "/api/videos",
                    files={"file": (video.name, fh, "video/mp4")},
                    data={"store_id": "corner"},
                )

        r = upload()
        assert r.status_code == 409
        detail = r.json()["detail"]
        assert "'corner' has no localization model" in detail and "mapping videos" in detail
        assert list(settings.videos_dir.iterdir()) == []
        assert list(settings.uploads_tmp_dir.iterdir()) == []
        with session_scope(settings.sqlalchemy_url) as db:
            assert db.execute(select(func.count()).select_from(Job)).scalar_one() == 0
        with session_scope(settings.sqlalchemy_url) as db:
            register_model_version(db, store_id="corner", path=str(tmp_path / "m"), metrics={})
        r = upload()
        assert r.status_code == 201, r.text
        assert r.json()["job"]["state"] == "queued"
