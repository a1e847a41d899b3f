"""A write is acknowledged only once it is committed.

An admin creates a store and opens it at once: the store is always there. And when the commit
itself fails (a busy database, a constraint checked at commit), the client gets an error, never
a 2xx for a write that was lost.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import event
from sqlalchemy.exc import OperationalError
from sqlalchemy.orm import Session

from backend.api.main import create_app
from backend.core.settings import Settings
from tests.support.auth import login_admin


class _Recorder:
    """Wraps the ASGI app: records when each response starts and when each commit happens."""

    def __init__(self, app: Any) -> None:
        self.app = app
        self.events: list[str] = []

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        async def _send(msg: Any) -> None:
            if msg["type"] == "http.response.start" and scope.get("method") == "POST":
                self.events.append(f"response {msg['status']}")
            await send(msg)

        await self.app(scope, receive, _send)


@pytest.fixture
def recorder(settings: Settings) -> Iterator[tuple[TestClient, _Recorder]]:
    rec = _Recorder(create_app(settings))

    def _after_commit(session: Session) -> None:
        rec.events.append("commit")

    event.listen(Session, "after_commit", _after_commit)
    try:
        with TestClient(rec, raise_server_exceptions=False) as client:
            yield client, rec
    finally:
        event.remove(Session, "after_commit", _after_commit)


def _store(slug: str) -> dict[str, object]:
    return {"slug": slug, "name": slug.title(), "width_m": 20, "height_m": 10}


def test_a_created_store_is_committed_before_the_client_hears_about_it(
    settings: Settings, recorder: tuple[TestClient, _Recorder]
) -> None:
    client, rec = recorder
    headers = login_admin(client, settings)
    for i in range(5):
        rec.events.clear()
        r = client.post("/api/stores", json=_store(f"corner-{i}"), headers=headers)
        assert r.status_code == 201, r.text
        # the transaction committed before the 201 left the server
        assert rec.events.index("commit") < rec.events.index("response 201"), rec.events
        got = client.get(f"/api/stores/corner-{i}")
        assert got.status_code == 200 and got.json()["name"] == f"Corner-{i}"


def test_a_commit_that_fails_answers_an_error_and_keeps_nothing(
    settings: Settings, recorder: tuple[TestClient, _Recorder], monkeypatch: pytest.MonkeyPatch
) -> None:
    client, _rec = recorder
    headers = login_admin(client, settings)

    def busy_commit(self: Session) -> None:
        raise OperationalError("COMMIT", {}, Exception("database is locked"))

    monkeypatch.setattr(Session, "commit", busy_commit)
    r = client.post("/api/stores", json=_store("lost-shop"), headers=headers)
    assert r.status_code >= 500, (r.status_code, r.text)
    monkeypatch.undo()
    assert client.get("/api/stores/lost-shop").status_code == 404
    # the server is fine afterwards: the same create now succeeds and is readable at once
    r = client.post("/api/stores", json=_store("lost-shop"), headers=headers)
    assert r.status_code == 201, r.text
    assert client.get("/api/stores/lost-shop").status_code == 200
