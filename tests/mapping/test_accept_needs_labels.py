"""The admin presses "Accept" before the placed pieces label enough frames to train on: the accept
is refused up front, in words that say how many frames there are, how many training needs and what
to do, and no job is queued (before, the job was queued and failed minutes later). The store page
says the count beforehand; once the admin has placed enough, the accept is queued and the page
names that job, so a reload follows it."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from sqlalchemy import func, select

from backend.core.settings import Settings
from backend.db.session import session_scope
from backend.jobs.models import Job
from tests.accounts.helpers import api, login
from tests.mapping.scenes import broken_aisle_run, demo_store_with_mapped_video
from worker.mapping.placement import PlanGrids
from worker.sim.paths import Planner
from worker.sim.render import Renderer
from worker.sim.store import build_demo_store

Run = tuple[dict[str, Any], list[Any], list[np.ndarray]]


@pytest.fixture(scope="module")
def run() -> Run:
    spec = build_demo_store()
    return broken_aisle_run(spec, Planner(spec), PlanGrids.for_spec(spec), Renderer(spec, 320, 240))


def _jobs(settings: Settings) -> int:
    with session_scope(settings.sqlalchemy_url, writes=False) as db:
        return int(db.execute(select(func.count()).select_from(Job)).scalar_one())


def _points_on_first_piece(client: TestClient, csrf: dict[str, str], run: Run) -> None:
    _doc, pieces, truths = run
    fr = pieces[0].frames
    pairs = [[int(fr[k]), *map(float, truths[0][k])] for k in (0, len(fr) - 1)]
    r = client.post(
        "/api/stores/demo/mapping/pieces/run.0/points", json={"pairs": pairs}, headers=csrf
    )
    assert r.status_code == 200, r.text


def test_an_accept_with_nothing_placed_is_refused_then_queued_once_pieces_are_placed(
    settings: Settings, run: Run
) -> None:
    demo_store_with_mapped_video(settings, run[0], "run.mp4")
    with api(settings) as client:
        csrf = {"X-CSRF-Token": login(client, "admin")}
        page = client.get("/api/stores/demo/mapping").json()
        assert page["labelled_frames"] == 0 and page["min_train_frames"] == 20
        assert page["accept_job"] is None
        all_zones = [z.name for z in build_demo_store().zones]
        assert page["zones_missing"] == all_zones  # nothing labelled: every zone is named
        jobs_before = _jobs(settings)
        r = client.post("/api/stores/demo/mapping/accept", headers=csrf)
        assert r.status_code == 409, r.text
        assert "label 0 frames" in r.json()["detail"] and "at least 20" in r.json()["detail"]
        assert _jobs(settings) == jobs_before  # nothing queued to fail later

        # two clicks place the first piece; the search then chains the second from it, and the
        # short stop between them is bridged: enough frames
        _points_on_first_piece(client, csrf, run)
        page = client.get("/api/stores/demo/mapping").json()
        assert page["labelled_frames"] >= 20, page["labelled_frames"]
        assert page["runs"][0]["labelled_frames"] == page["labelled_frames"]
        # the run goes up one aisle: its zones are labelled now, the rest of the store is named
        missing = set(page["zones_missing"])
        assert 0 < len(all_zones) - len(missing) <= 3 and missing < set(all_zones), missing
        r = client.post("/api/stores/demo/mapping/accept", headers=csrf)
        assert r.status_code == 202, r.text
        job = r.json()
        assert job["state"] == "queued" and _jobs(settings) == jobs_before + 1
        # the store page names it (a reloaded page shows its bar)
        page = client.get("/api/stores/demo/mapping").json()
        assert page["accept_job"]["id"] == job["id"]
        assert page["accept_job"]["state"] == "queued"


def test_an_accept_whose_one_placed_piece_labels_too_few_frames_is_refused_in_words(
    settings: Settings, run: Run
) -> None:
    """A video whose only piece is 4.5 s long: placed by the admin's points, it labels 15
    frames at 3 per second, fewer than the 20 training needs."""
    doc = copy.deepcopy(run[0])
    doc["pieces"] = [d for d in doc["pieces"] if d["id"] == "run.0"]
    demo_store_with_mapped_video(settings, doc, "short.mp4")
    with api(settings) as client:
        csrf = {"X-CSRF-Token": login(client, "admin")}
        _points_on_first_piece(client, csrf, run)
        page = client.get("/api/stores/demo/mapping").json()
        assert page["pieces"][0]["status"] == "placed"
        assert 0 < page["labelled_frames"] < 20, page["labelled_frames"]
        jobs_before = _jobs(settings)
        r = client.post("/api/stores/demo/mapping/accept", headers=csrf)
        assert r.status_code == 409, r.text
        detail = r.json()["detail"]
        assert f"label {page['labelled_frames']} frames" in detail, detail
        assert "place more pieces" in detail and "upload more mapping video" in detail
        assert _jobs(settings) == jobs_before
