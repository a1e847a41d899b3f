"""The admin onboards a store in the API: uploads a mapping video and its depth, maps it in the
worker, sees the pieces on the plan with their scores, corrects one with two points, accepts.
Mapping videos never show up as shopper videos or sessions."""

from __future__ import annotations

import io
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from backend.api.main import create_app
from backend.core.settings import Settings
from backend.db.session import session_scope
from backend.domain.planfit import POINTS_SETTLE_M
from backend.stores.service import upsert_store
from backend.stores.spec import StoreSpec
from tests.conftest import settings_env
from tests.support.auth import login_admin


@pytest.fixture
def client(settings: Settings, mapping_dir: tuple[Path, Path]):  # type: ignore[no-untyped-def]
    store, _hidden = mapping_dir
    with session_scope(settings.sqlalchemy_url) as db:
        upsert_store(
            db,
            spec=StoreSpec.load(store / "store.json"),
            stores_root=settings.stores_dir,
            source_dir=None,
        )
    with TestClient(create_app(settings)) as c:
        c.headers.update(login_admin(c, settings))
        yield c


def _depth_zip(folder: Path) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as zf:
        for p in sorted(folder.glob("*.png")):
            zf.write(p, p.name)
    return buf.getvalue()


def test_bad_mapping_uploads_are_refused_in_words(
    client: TestClient, settings: Settings, tmp_path: Path
) -> None:
    r = client.post(
        "/api/stores/demo/mapping-videos",
        files={"file": ("notes.mp4", b"shopping list", "video/mp4")},
    )
    assert r.status_code == 415 and "text file" in r.json()["detail"]
    r = client.post(
        "/api/stores/nowhere/mapping-videos",
        files={"file": ("a.mp4", b"\x00\x00\x00\x18ftypmp42rest", "video/mp4")},
    )
    assert r.status_code == 404 and "no store" in r.json()["detail"]
    assert client.get("/api/stores/demo/mapping-videos").json() == []
    assert not (settings.data_dir / "mapping").exists() or not any(
        (settings.data_dir / "mapping").rglob("*.mp4")
    )


@pytest.mark.slow
def test_admin_maps_a_store_from_its_video(
    client: TestClient, settings: Settings, mapping_dir: tuple[Path, Path]
) -> None:
    store, _hidden = mapping_dir
    video = store / "mapping" / "trip-00.mp4"
    r = client.post(
        "/api/stores/demo/mapping-videos",
        files={"file": (video.name, video.read_bytes(), "video/mp4")},
    )
    assert r.status_code == 201, r.text
    mv = r.json()
    assert mv["state"] == "uploaded" and mv["depth_frames"] == 0
    # a depth ZIP with a stray file is refused and changes nothing
    bad = io.BytesIO()
    with zipfile.ZipFile(bad, "w") as zf:
        zf.writestr("readme.txt", "hi")
    r = client.post(
        f"/api/stores/demo/mapping-videos/{mv['id']}/depth",
        files={"file": ("depth.zip", bad.getvalue(), "application/zip")},
    )
    assert r.status_code == 422 and "readme.txt" in r.json()["detail"]
    r = client.post(
        f"/api/stores/demo/mapping-videos/{mv['id']}/depth",
        files={"file": ("depth.zip", _depth_zip(store / "mapping" / "trip-00_depth"), "application/zip")},
    )  # fmt: skip
    assert r.status_code == 200, r.text
    n_depth = len(list((store / "mapping" / "trip-00_depth").glob("*.png")))
    assert r.json()["depth_frames"] == n_depth
    # never a shopper video or session
    assert client.get("/api/videos").json() == []
    assert client.get("/api/sessions").json() == []
    r = client.post(f"/api/stores/demo/mapping-videos/{mv['id']}/map")
    assert r.status_code == 202, r.text
    assert r.json()["kind"] == "map"
    subprocess.run(
        [sys.executable, "-m", "backend.cli", "worker", "--exit-when-idle"],
        env=settings_env(settings),
        check=True,
        timeout=600,
    )
    listed = client.get("/api/stores/demo/mapping-videos").json()
    assert listed[0]["state"] == "mapped", listed
    assert listed[0]["summary"]["placed"] >= 1
    m = client.get("/api/stores/demo/mapping").json()
    placed = [p for p in m["pieces"] if p["status"] == "placed"]
    assert placed and all(p["path"] and p["placement"]["scan_m"] is not None for p in placed)
    # the admin corrects a piece with two points: its path moves to them, the residual shows
    p = placed[0]
    f0, f1 = p["frames"][0], p["frames"][-1]
    (x0, y0), (x1, y1) = p["path"][0], p["path"][-1]
    r = client.post(
        f"/api/stores/demo/mapping/pieces/{p['id']}/points",
        json={"pairs": [[f0, x0 + 0.3, y0], [f1, x1 + 0.3, y1]]},
    )
    assert r.status_code == 200, r.text
    pl = r.json()["placement"]
    assert pl["method"] == "points"
    # the plan settles the piece within the points' tolerance (0.3 m is within a click's error,
    # so the shelves may take it back) and the answer says by how much
    assert "settled" in pl and pl["residual_m"] <= POINTS_SETTLE_M
    if pl["settled"] is None:
        assert pl["residual_m"] < 0.2
    else:
        assert pl["settled"]["shift_m"] > 0 or pl["settled"]["turn_deg"] != 0
    moved = next(
        q for q in client.get("/api/stores/demo/mapping").json()["pieces"] if q["id"] == p["id"]
    )
    first = np.hypot(moved["path"][0][0] - (x0 + 0.3), moved["path"][0][1] - y0)
    last = np.hypot(moved["path"][-1][0] - (x1 + 0.3), moved["path"][-1][1] - y1)
    assert (first + last) / 2 == pytest.approx(pl["residual_m"], abs=0.02)
    r = client.post(
        f"/api/stores/demo/mapping/pieces/{p['id']}/points", json={"pairs": [[f0, 1, 1], [f1]]}
    )
    assert r.status_code == 422
    assert client.get("/api/stores/demo").json()["has_model"] is False
    assert client.get("/api/stores/demo/models").json() == []
    # accept: labels from the placed pieces, then a model trained on them (few epochs: the
    # story, not the accuracy) registered and activated by the same job
    promised = client.get("/api/stores/demo/mapping").json()["labelled_frames"]
    r = client.post("/api/stores/demo/mapping/accept", params={"epochs": 2})
    assert r.status_code == 202 and r.json()["kind"] == "map", r.text
    job_id = r.json()["id"]
    subprocess.run(
        [sys.executable, "-m", "backend.cli", "worker", "--exit-when-idle"],
        env=settings_env(settings),
        check=True,
        timeout=900,
    )
    job = client.get(f"/api/jobs/{job_id}").json()
    assert job["state"] == "succeeded", job
    assert client.get("/api/stores/demo").json()["has_model"] is True
    versions = client.get("/api/stores/demo/models").json()
    assert len(versions) == 1 and versions[0]["active"] is True, versions
    labels = settings.data_dir / "mapping" / "demo" / "labels"
    assert any(p.name.startswith("train_set") for p in labels.rglob("*")), list(labels.rglob("*"))
    # the store page said beforehand how many frames the accept would label: it did
    written = (labels / "train_set" / "train_set.txt").read_text().splitlines()
    assert len(written) == promised >= 20
