"""A localized session whose frames mostly do not look like the store is held for review.

It is not counted in analytics and says why; an administrator includes it (and only an
administrator can); a session the localizer placed well is ready, with its quality score.
"""

from __future__ import annotations

import numpy as np
from fastapi.testclient import TestClient

from backend.core.settings import Settings
from tests.accounts.helpers import STORE_ID, admin_bearer, api, bearer, make_store, make_users
from tests.support.written import wait_status, write_session


def _localized(settings: Settings, sid: str, n: int, unlocalized: int) -> None:
    """A written localized session of n frames whose last `unlocalized` frames were not placed."""
    write_session(settings, sid, STORE_ID, n, unlocalized=unlocalized)


def _sessions_in_analytics(client: TestClient, headers: dict[str, str]) -> int:
    r = client.get(
        "/api/analytics/dwell",
        params={"store_id": STORE_ID, "source": "localized"},
        headers=headers,
    )
    assert r.status_code == 200, r.text
    return int(r.json()["sessions"])


def test_a_session_that_does_not_look_like_the_store_waits_for_an_admin(
    settings: Settings,
) -> None:
    make_users(settings)
    make_store(settings)
    _localized(settings, "good-run", 100, 0)
    _localized(settings, "wrong-store", 100, 82)
    with api(settings) as client:
        admin = admin_bearer(client)
        manager = bearer(client, admin, "manager")
        good = wait_status(client, "good-run", admin)
        held = wait_status(client, "wrong-store", admin)

        assert good["status"] == "ready"
        q = good["summary"]["quality"]
        assert q["localized_share"] == 1.0 and q["mean_sigma_m"] == np.float32(0.4)
        assert q["score"] == 100.0 and good["summary"]["review_reason"] is None

        assert held["status"] == "needs_review", held
        reason = held["summary"]["review_reason"]
        assert reason.startswith(
            "82 % of frames do not look like this store: is it the right store?"
        )
        assert held["summary"]["quality"]["unlocalized_frames"] == 82
        assert held["ingested_at"] is None
        # held out of analytics: only the good session counts
        assert _sessions_in_analytics(client, manager) == 1
        # its trajectory can be looked at before it is included, but not exported
        held_traj = client.get("/api/sessions/wrong-store/trajectory", headers=manager)
        assert held_traj.status_code == 200, held_traj.text
        assert held_traj.json()["n"] == 100 and held_traj.json()["zone_id"].count(-1) == 82
        csv = client.get("/api/sessions/wrong-store/trajectory.csv", headers=admin)
        assert csv.status_code == 409
        listed = client.get(
            "/api/sessions", params={"status": "needs_review"}, headers=manager
        ).json()
        assert [s["id"] for s in listed] == ["wrong-store"]

        # a manager cannot include it; an admin can, once
        r = client.post("/api/sessions/wrong-store/include", headers=manager)
        assert r.status_code == 403, r.text
        r = client.post("/api/sessions/wrong-store/include", headers=admin)
        assert r.status_code == 200, r.text
        assert r.json()["status"] == "ready" and r.json()["summary"]["included_by"] == "admin"
        assert _sessions_in_analytics(client, manager) == 2
        traj = client.get("/api/sessions/wrong-store/trajectory", headers=admin).json()
        assert traj["n"] == 100 and traj["zone_id"].count(-1) == 82
        again = client.post("/api/sessions/wrong-store/include", headers=admin)
        assert again.status_code == 409 and "not waiting for review" in again.json()["detail"]
        assert client.post("/api/sessions/nope/include", headers=admin).status_code == 404
