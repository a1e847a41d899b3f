"""The admin drags, turns and mirrors a mapped piece through the API: the piece moves as asked,
its share off free space is recomputed on the store's plan, and only admins may do it."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from fastapi.testclient import TestClient

from backend.core.settings import Settings
from tests.accounts.helpers import api, login
from tests.mapping.scenes import demo_store_with_mapped_video
from worker.sim.store import aisle_centre_x


def _piece() -> dict[str, object]:
    """A straight stretch up aisle 2 of the demo store, seen in its own (turned) frame."""
    x = aisle_centre_x(2)
    truth = np.c_[np.full(30, x), np.linspace(5.6, 10.8, 30)]
    th = 0.8
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    local = (truth - truth[0]) @ R  # so that local @ R.T + truth[0] == truth
    uv = np.tile([[0.0, 1.0]], (30, 1)) @ R
    return {
        "id": "trip.0",
        "run_id": "trip",
        "frames": list(range(0, 120, 4)),
        "span_s": [0.0, 11.6],
        "xy": local.tolist(),
        "uv": uv.tolist(),
        "scale": 1.0,
        "checks": {},
        "candidate": {"R": R.tolist(), "t": truth[0].tolist(), "method": "chain", "cost": 0.1},
        "placement": {"R": R.tolist(), "t": truth[0].tolist(), "method": "chain", "cost": 0.1},
        "status": "placed",
    }


@pytest.fixture
def client(settings: Settings) -> Iterator[TestClient]:
    doc = {"version": 1, "runs": [], "pieces": [_piece()], "unplaced_spans": []}
    demo_store_with_mapped_video(settings, doc, "trip.mp4")
    with api(settings) as c:
        yield c


def _path(client: TestClient) -> np.ndarray:
    m = client.get("/api/stores/demo/mapping").json()
    return np.asarray(m["pieces"][0]["path"])


def test_admin_turns_and_shifts_a_piece_and_sees_its_score(client: TestClient) -> None:
    csrf = {"X-CSRF-Token": login(client, "admin")}
    url = "/api/stores/demo/mapping/pieces/trip.0/transform"
    start = _path(client)
    # turned a quarter about its centroid, the aisle's path now runs through the gondolas
    r = client.post(url, json={"rotate_deg": 90}, headers=csrf)
    assert r.status_code == 200, r.text
    turned = r.json()
    assert turned["status"] == "placed" and turned["placement"]["method"] == "moved"
    assert turned["placement"]["blocked_frac"] > 0.2
    across = _path(client)
    np.testing.assert_allclose(across.mean(0), start.mean(0), atol=1e-6)
    assert np.ptp(across[:, 0]) > 4.0 and np.ptp(across[:, 1]) < 0.01
    # turned back and shifted: in the aisle again, free of shelves, moved as asked
    r = client.post(url, json={"rotate_deg": -90, "dx": 0.0, "dy": -0.3}, headers=csrf)
    assert r.status_code == 200
    assert r.json()["placement"]["blocked_frac"] == 0.0
    np.testing.assert_allclose(_path(client), start + np.array([0.0, -0.3]), atol=1e-6)
    # mirrored twice: where it was
    for _ in range(2):
        r = client.post(url, json={"mirror": True}, headers=csrf)
        assert r.status_code == 200
    np.testing.assert_allclose(_path(client), start + np.array([0.0, -0.3]), atol=1e-6)
    # the same body twice moves it twice (each nudge composes with where the piece is now)
    client.post(url, json={"dx": 0.25}, headers=csrf)
    client.post(url, json={"dx": 0.25}, headers=csrf)
    np.testing.assert_allclose(_path(client), start + np.array([0.5, -0.3]), atol=1e-6)


def test_bad_nudges_and_other_roles_are_refused(client: TestClient) -> None:
    csrf = {"X-CSRF-Token": login(client, "admin")}
    url = "/api/stores/demo/mapping/pieces/{}/transform"
    r = client.post(url.format("trip.9"), json={"dx": 1}, headers=csrf)
    assert r.status_code == 404 and "no piece" in r.json()["detail"]
    r = client.post(url.format("trip.0"), json={"rotate_deg": 1e9}, headers=csrf)
    assert r.status_code == 422
    start = _path(client)
    for role in ("manager", "analyst", "uploader"):
        client.cookies.clear()
        csrf = {"X-CSRF-Token": login(client, role)}
        r = client.post(url.format("trip.0"), json={"dx": 1}, headers=csrf)
        assert r.status_code == 403, role
    np.testing.assert_allclose(_path(client), start)


def test_a_piece_dragged_off_the_plan_is_off_free_space(client: TestClient) -> None:
    csrf = {"X-CSRF-Token": login(client, "admin")}
    r = client.post(
        "/api/stores/demo/mapping/pieces/trip.0/transform", json={"dx": -30.0}, headers=csrf
    )
    assert r.status_code == 200 and r.json()["placement"]["blocked_frac"] == 1.0
