"""Every route in the OpenAPI schema, for every role: allowed, forbidden (403) or sign in (401)."""

from __future__ import annotations

import re
from collections.abc import Iterator
from datetime import date
from pathlib import Path
from typing import Any

import pytest
from fastapi import APIRouter, Depends
from fastapi.testclient import TestClient

from backend.api.security import PUBLIC, authorize, policy_for
from backend.core.settings import Settings
from tests.accounts.helpers import PASSWORDS, STORE_ID, admin_bearer, api, bearer
from tests.support.videos import write_video

ROLES = ("admin", "manager", "analyst", "uploader")
PUBLIC_ROUTES = {("GET", "/api/health"), ("POST", "/api/auth/login")}


def expected_roles(method: str, path: str) -> set[str]:
    """The issue's rules, written out independently of backend/api/security.py's table."""
    if (method, path) in PUBLIC_ROUTES:
        return {"anonymous", *ROLES}
    if path in ("/api/auth/me", "/api/auth/logout"):
        return set(ROLES)
    if path.startswith(("/api/users", "/api/auth/")):
        return {"admin"}
    if path.startswith("/api/analytics/export/") or path.endswith("/trajectory.csv"):
        return {"admin", "analyst"}
    if (method, path) == ("POST", "/api/videos"):
        return {"admin", "uploader"}
    if (method, path) == ("POST", "/api/jobs/{job_id}/cancel"):
        return {"admin", "uploader"}
    if method == "POST" and path.endswith("/scene"):
        # Opening a session's viewer is looking at it.
        return {"admin", "manager", "analyst", "uploader"}
    if method != "GET":
        return {"admin"}  # store setup and anything else that changes things
    if path.startswith("/api/analytics/"):
        return {"admin", "manager", "analyst"}
    if path.startswith(("/api/stores", "/api/jobs", "/api/sessions", "/api/videos")):
        return {"admin", "manager", "analyst", "uploader"}
    return {"admin"}


@pytest.fixture
def world(settings: Settings, users: dict[str, int], tmp_path: Path) -> Iterator[dict[str, Any]]:
    """A running app, a bearer token per role, and one upload by 'uploader', one by 'other'."""
    with api(settings) as client:
        admin = admin_bearer(client)
        headers = {"anonymous": {}, "admin": admin}
        for role in ("manager", "analyst", "uploader", "other"):
            headers[role] = bearer(client, admin, role)
        uploads = {}
        for who, frames in (("uploader", 8), ("other", 9)):
            clip = write_video(tmp_path / f"{who}.mp4", frames=frames)
            with open(clip, "rb") as fh:
                r = client.post(
                    "/api/videos",
                    files={"file": (clip.name, fh, "video/mp4")},
                    data={"store_id": STORE_ID},
                    headers=headers[who],
                )
            assert r.status_code == 201, r.text
            uploads[who] = r.json()
        yield {"client": client, "headers": headers, "uploads": uploads, "users": users}


def _fill(path: str, upload: dict[str, Any], users: dict[str, int]) -> str:
    values = {
        "store_id": STORE_ID,
        "job_id": str(upload["job"]["id"]),
        "video_id": upload["video"]["id"],
        "session_id": upload["session_id"],
        "user_id": str(users["manager"]),
        "dataset": "dwell",
        "fmt": "csv",
        "frame_index": "0",
        "piece_id": "trip.0",
        "version": "v1",
    }

    def one(m: re.Match[str]) -> str:
        assert m.group(1) in values, f"no plausible value for path parameter {m.group(1)!r}"
        return values[m.group(1)]

    return re.sub(r"\{(\w+)\}", one, path)


def _query(op: dict[str, Any]) -> dict[str, str]:
    """Plausible values for the required query parameters."""
    out: dict[str, str] = {}
    for p in op.get("parameters", []):
        if p.get("in") != "query" or not p.get("required"):
            continue
        schema = p.get("schema", {})
        if p["name"] == "store_id":
            out[p["name"]] = STORE_ID
        elif schema.get("format") == "date" or "date" in p["name"]:
            out[p["name"]] = date(2026, 3, 2).isoformat()
        elif schema.get("type") in ("integer", "number"):
            out[p["name"]] = "1"
        else:
            out[p["name"]] = "x"
    return out


def _operations(client: TestClient) -> list[tuple[str, str, dict[str, Any]]]:
    spec = client.get("/api/openapi.json").json()
    return [
        (method.upper(), path, op)
        for path, ops in spec["paths"].items()
        for method, op in ops.items()
        if method in ("get", "post", "put", "patch", "delete")
    ]


def test_every_route_has_an_explicit_policy_entry(settings: Settings) -> None:
    with api(settings) as client:
        ops = _operations(client)
    assert len(ops) >= 30
    missing = [f"{m} {p}" for m, p, _ in ops if policy_for(m, p) is None]
    assert missing == [], f"add these routes to POLICY in backend/api/security.py: {missing}"


def test_each_role_reaches_exactly_the_routes_the_issue_gives_it(world: dict[str, Any]) -> None:
    client: TestClient = world["client"]
    own = world["uploads"]["uploader"]
    checked, wrong = 0, []
    for method, path, op in _operations(client):
        url = _fill(path, own, world["users"])
        # Logout last, or the token-less cookie session would end mid-test (tokens survive it).
        for who in ("anonymous", *ROLES):
            r = client.request(method, url, params=_query(op), headers=world["headers"][who])
            allowed = who in expected_roles(method, path)
            if allowed:
                ok = r.status_code not in (401, 403)
            elif who == "anonymous":
                ok = r.status_code == 401
            else:
                ok = r.status_code == 403
            if not ok:
                wrong.append(f"{who} {method} {path} -> {r.status_code} {r.text[:120]}")
            assert r.status_code < 500, f"{who} {method} {url}: {r.status_code} {r.text[:300]}"
            checked += 1
    assert wrong == []
    assert checked >= 30 * 5


def test_public_entries_are_only_health_login_docs_and_the_app(world: dict[str, Any]) -> None:
    client: TestClient = world["client"]
    public = {(m, p) for m, p, _ in _operations(client) if policy_for(m, p) is PUBLIC}
    assert public == PUBLIC_ROUTES
    for url in ("/api/openapi.json", "/api/docs", "/", "/stores/corner"):
        assert client.get(url).status_code == 200, url


def test_uploaders_see_only_their_own_videos_jobs_and_sessions(world: dict[str, Any]) -> None:
    client: TestClient = world["client"]
    h, mine, theirs = world["headers"], world["uploads"]["uploader"], world["uploads"]["other"]
    jobs = client.get("/api/jobs", headers=h["uploader"]).json()
    assert [j["id"] for j in jobs] == [mine["job"]["id"]]
    videos = client.get("/api/videos", headers=h["uploader"]).json()
    assert [v["id"] for v in videos] == [mine["video"]["id"]]
    sessions = client.get("/api/sessions", headers=h["uploader"]).json()
    assert [s["id"] for s in sessions] == [mine["session_id"]]
    for url in (
        f"/api/jobs/{theirs['job']['id']}",
        f"/api/videos/{theirs['video']['id']}",
        f"/api/sessions/{theirs['session_id']}",
        f"/api/sessions/{theirs['session_id']}/frames",
    ):
        r = client.get(url, headers=h["uploader"])
        assert r.status_code == 403 and "another user" in r.json()["detail"], url
    cancel = client.post(f"/api/jobs/{theirs['job']['id']}/cancel", headers=h["uploader"])
    assert cancel.status_code == 403
    assert (
        client.get(f"/api/jobs/{theirs['job']['id']}", headers=h["other"]).json()["state"]
        == "queued"
    )
    # A manager sees everyone's.
    assert len(client.get("/api/jobs", headers=h["manager"]).json()) == 2
    mine_now = client.post(f"/api/jobs/{mine['job']['id']}/cancel", headers=h["uploader"])
    assert mine_now.status_code == 200 and mine_now.json()["state"] == "cancelled"


def test_uploads_record_who_uploaded_them(world: dict[str, Any], settings: Settings) -> None:
    from backend.db.session import session_scope
    from backend.jobs.models import Job
    from backend.videos.models import Video

    mine = world["uploads"]["uploader"]
    with session_scope(settings.sqlalchemy_url) as db:
        video = db.get(Video, mine["video"]["id"])
        job = db.get(Job, mine["job"]["id"])
        assert video is not None and job is not None
        assert video.uploaded_by == job.created_by == world["users"]["uploader"]


def test_a_route_missing_from_the_policy_is_admin_only(
    settings: Settings, users: dict[str, int]
) -> None:
    from backend.api.main import create_app

    app = create_app(settings)
    extra = APIRouter()

    # POST: the app's catch-all for the single-page app already answers every GET path.
    @extra.post("/api/new-feature")
    def new_feature() -> dict[str, bool]:
        return {"ok": True}

    app.include_router(extra, dependencies=[Depends(authorize)])
    with TestClient(app) as client:
        admin = admin_bearer(client)
        assert client.post("/api/new-feature", headers=admin).json() == {"ok": True}
        for role in ("manager", "analyst", "uploader"):
            r = client.post("/api/new-feature", headers=bearer(client, admin, role))
            assert r.status_code == 403, role
        assert client.post("/api/new-feature").status_code == 401


def test_every_unsafe_route_needs_the_csrf_header_with_a_cookie(world: dict[str, Any]) -> None:
    client: TestClient = world["client"]
    own = world["uploads"]["uploader"]
    r = client.post("/api/auth/login", json={"username": "admin", "password": PASSWORDS["admin"]})
    assert r.status_code == 200
    csrf = r.json()["csrf_token"]
    unsafe = [(m, p) for m, p, _ in _operations(client) if m != "GET"]
    assert len(unsafe) >= 8
    for method, path in unsafe:
        if (method, path) in PUBLIC_ROUTES:
            continue
        url = _fill(path, own, world["users"])
        bare = client.request(method, url)
        assert bare.status_code == 403, (method, path, bare.status_code)
        assert bare.json()["detail"] == "CSRF token missing or wrong"
        if path != "/api/auth/logout":
            with_header = client.request(method, url, headers={"X-CSRF-Token": csrf})
            assert with_header.status_code != 403, (method, path, with_header.text[:200])
