"""A store's model versions through the API: listed newest first with the validation figures the
training recorded, switched by an admin (one active at a time), refused to other roles."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from backend.core.settings import Settings
from backend.db.session import session_scope
from backend.modelversions.service import get_active_model_version, register_model_version
from tests.accounts.helpers import STORE_ID, api, login, make_store, make_users


def _metrics(pos_mean: float) -> dict[str, Any]:
    """The shape `worker.train.trainer.train_store_model` records (plus accept's labels)."""
    figures = {
        "pos_mean_m": pos_mean,
        "pos_median_m": pos_mean / 2,
        "ori_mean_deg": 7.5,
        "ori_median_deg": 4.0,
        "zone_acc_pct": 88.0,
    }
    return {
        "train_frames": 400,
        "val_frames": 90,
        "train_seconds": 61.2,
        "val": {"posenet": figures, "knn": {**figures, "pos_mean_m": pos_mean + 0.1}},
        "labels": {"source": "sfm", "frames": 490},
    }


@pytest.fixture
def client(settings: Settings, tmp_path: Path) -> Iterator[TestClient]:
    make_users(settings)
    make_store(settings)
    make_store(settings, slug="other-shop")
    with session_scope(settings.sqlalchemy_url) as db:
        for i, pos in enumerate((0.9, 0.6)):
            (tmp_path / f"m{i}").mkdir()
            register_model_version(
                db,
                store_id=STORE_ID,
                path=str(tmp_path / f"m{i}"),
                metrics=_metrics(pos),
                version=f"v{i + 1}",
            )
        register_model_version(
            db, store_id="other-shop", path=str(tmp_path / "m0"), metrics={}, version="v1"
        )
    with api(settings) as c:
        yield c


def test_versions_are_listed_newest_first_with_their_validation_figures(
    client: TestClient,
) -> None:
    login(client, "analyst")
    r = client.get(f"/api/stores/{STORE_ID}/models")
    assert r.status_code == 200, r.text
    rows = r.json()
    assert [m["version"] for m in rows] == ["v2", "v1"]
    assert [m["active"] for m in rows] == [True, False]  # registering activates
    v2 = rows[0]
    assert v2["validation"]["posenet"]["pos_mean_m"] == 0.6
    assert v2["validation"]["knn"]["pos_mean_m"] == pytest.approx(0.7)
    assert v2["validation"]["posenet"]["zone_acc_pct"] == 88.0
    assert (v2["train_frames"], v2["val_frames"], v2["labels_source"]) == (400, 90, "sfm")
    assert "path" not in v2  # the server's folders are not shown to every role
    # a store without any training record still lists its version, with no figures
    other = client.get("/api/stores/other-shop/models").json()
    assert other[0]["validation"] == {} and other[0]["train_frames"] is None
    assert client.get("/api/stores/nowhere/models").status_code == 404


def test_activating_a_version_makes_it_the_only_active_one(
    client: TestClient, settings: Settings
) -> None:
    csrf = login(client, "admin")
    r = client.post(f"/api/stores/{STORE_ID}/models/v1/activate", headers={"X-CSRF-Token": csrf})
    assert r.status_code == 200, r.text
    assert r.json()["version"] == "v1" and r.json()["active"] is True
    rows = client.get(f"/api/stores/{STORE_ID}/models").json()
    assert {m["version"]: m["active"] for m in rows} == {"v2": False, "v1": True}
    with session_scope(settings.sqlalchemy_url) as db:
        # what the worker's localize job looks up for the next video
        active = get_active_model_version(db, store_id=STORE_ID)
        assert active is not None and active.version == "v1"
        # another store's active version is left alone
        other = get_active_model_version(db, store_id="other-shop")
        assert other is not None and other.version == "v1"
    # and back
    r = client.post(f"/api/stores/{STORE_ID}/models/v2/activate", headers={"X-CSRF-Token": csrf})
    assert r.status_code == 200
    rows = client.get(f"/api/stores/{STORE_ID}/models").json()
    assert [m["active"] for m in rows] == [True, False]


def test_only_admins_activate_and_unknown_versions_are_404(client: TestClient) -> None:
    for role in ("manager", "analyst", "uploader"):
        client.cookies.clear()
        csrf = login(client, role)
        assert client.get(f"/api/stores/{STORE_ID}/models").status_code == 200
        r = client.post(
            f"/api/stores/{STORE_ID}/models/v1/activate", headers={"X-CSRF-Token": csrf}
        )
        assert r.status_code == 403, (role, r.text)
    client.cookies.clear()
    csrf = login(client, "admin")
    rows = client.get(f"/api/stores/{STORE_ID}/models").json()
    assert [m["active"] for m in rows] == [True, False]  # nothing changed
    for url in (
        f"/api/stores/{STORE_ID}/models/v9/activate",
        "/api/stores/nowhere/models/v1/activate",
    ):
        r = client.post(url, headers={"X-CSRF-Token": csrf})
        assert r.status_code == 404 and "no " in r.json()["detail"]
    # another store's version name does not activate it here
    r = client.post("/api/stores/other-shop/models/v2/activate", headers={"X-CSRF-Token": csrf})
    assert r.status_code == 404


def test_a_version_whose_files_are_gone_is_not_activated(
    client: TestClient, tmp_path: Path
) -> None:
    csrf = login(client, "admin")
    (tmp_path / "m0").rmdir()
    r = client.post(f"/api/stores/{STORE_ID}/models/v1/activate", headers={"X-CSRF-Token": csrf})
    assert r.status_code == 409 and "no files" in r.json()["detail"]
    rows = client.get(f"/api/stores/{STORE_ID}/models").json()
    assert [m["active"] for m in rows] == [True, False]
