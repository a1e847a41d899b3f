"""The admin places one piece of a broken mapping run on the store page (through the API): the next
piece of the run, which the whole-floor search had put in a look-alike aisle, is searched again
chained from it and moves to where the cart was; a drag is scored against the shelves again."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from backend.core.settings import Settings
from tests.accounts.helpers import api, login
from tests.mapping.scenes import broken_aisle_run, demo_store_with_mapped_video
from worker.mapping.placement import PlanGrids
from worker.sim.paths import Planner
from worker.sim.render import Renderer
from worker.sim.store import build_demo_store


@pytest.fixture(scope="module")
def run() -> tuple[dict[str, Any], list[Any], list[np.ndarray]]:
    spec = build_demo_store()
    return broken_aisle_run(spec, Planner(spec), PlanGrids.for_spec(spec), Renderer(spec, 320, 240))


@pytest.fixture
def client(settings: Settings, run: tuple[dict[str, Any], Any, Any]) -> Iterator[TestClient]:
    demo_store_with_mapped_video(settings, run[0], "run.mp4")
    with api(settings) as c:
        yield c


def _error(piece: dict[str, Any], truth: np.ndarray) -> float:
    return float(np.linalg.norm(np.asarray(piece["path"]) - truth, axis=1).mean())


def test_points_on_a_piece_place_the_next_one_of_its_run(
    client: TestClient, run: tuple[dict[str, Any], list[Any], list[np.ndarray]]
) -> None:
    _doc, pieces, truths = run
    csrf = {"X-CSRF-Token": login(client, "admin")}
    before = {p["id"]: p for p in client.get("/api/stores/demo/mapping").json()["pieces"]}
    assert before["run.0"]["status"] == "needs points"
    assert before["run.1"]["placement"] is None or _error(before["run.1"], truths[1]) > 2.0
    fr = pieces[0].frames
    pairs = [[int(fr[k]), *map(float, truths[0][k])] for k in (0, len(fr) - 1)]
    r = client.post(
        "/api/stores/demo/mapping/pieces/run.0/points", json={"pairs": pairs}, headers=csrf
    )
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["rechained"] == ["run.1"]
    # the admin's own piece is scored against the plan too: in the aisle, its depth on the shelves
    assert body["placement"]["scan_m"] < 0.22 and body["placement"]["cost"] is not None
    after = {p["id"]: p for p in client.get("/api/stores/demo/mapping").json()["pieces"]}
    assert after["run.1"]["status"] == "placed"
    assert after["run.1"]["placement"]["chained_from"] == "run.0"
    assert _error(after["run.1"], truths[1]) < 0.15
    # dragged 1.3 m sideways, into the gondola: off free space, and its depth no longer ends on
    # the shelves the plan has there
    r = client.post(
        "/api/stores/demo/mapping/pieces/run.1/transform", json={"dx": 1.3}, headers=csrf
    )
    assert r.status_code == 200, r.text
    moved = r.json()["placement"]
    assert moved["method"] == "moved" and moved["blocked_frac"] > 0.5
    assert moved["scan_m"] > after["run.1"]["placement"]["scan_m"] + 0.1, moved


def test_points_the_pieces_path_cannot_fit_are_refused_in_words(
    client: TestClient, run: tuple[dict[str, Any], list[Any], list[np.ndarray]]
) -> None:
    """The admin's second click lands 1.6 m past where the piece ends (or SfM made its path too
    long): no rigid pose fits both points. Nothing is placed or chained, the answer says why, and
    the store page keeps the fit as the piece's candidate, marked, with the piece still waiting."""
    _doc, pieces, truths = run
    csrf = {"X-CSRF-Token": login(client, "admin")}
    before = {p["id"]: p for p in client.get("/api/stores/demo/mapping").json()["pieces"]}
    fr = pieces[0].frames
    far = truths[0][-1] + 1.6 * (truths[0][-1] - truths[0][0]) / np.linalg.norm(
        truths[0][-1] - truths[0][0]
    )
    pairs = [[int(fr[0]), *map(float, truths[0][0])], [int(fr[-1]), *map(float, far)]]
    r = client.post(
        "/api/stores/demo/mapping/pieces/run.0/points", json={"pairs": pairs}, headers=csrf
    )
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["rechained"] == [] and body["placement"] is None, body
    assert body["candidate"]["misfit"] is True and body["candidate"]["residual_m"] > 0.5
    assert "do not fit" in body["message"] and "re-record" in body["message"]
    after = {p["id"]: p for p in client.get("/api/stores/demo/mapping").json()["pieces"]}
    assert after["run.0"]["status"] == "needs points" and after["run.0"]["placement"] is None
    assert after["run.1"]["placement"] == before["run.1"]["placement"]
