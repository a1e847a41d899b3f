"""Accounts, a store and signed-in clients for API tests."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from fastapi.testclient import TestClient

from backend.accounts.models import Role
from backend.accounts.service import create_user
from backend.api.main import create_app
from backend.core.settings import Settings
from backend.db.session import session_scope
from backend.domain.spec import StoreSpec, Zone
from backend.stores.service import upsert_store

PASSWORDS = {r.value: f"{r.value}-password-1" for r in Role}
STORE_ID = "corner"


def make_users(settings: Settings) -> dict[str, int]:
    """One user per role (named after it) and a second uploader, 'other'; returns ids."""
    ids: dict[str, int] = {}
    with session_scope(settings.sqlalchemy_url) as db:
        for role in Role:
            ids[role.value] = create_user(
                db, username=role.value, password=PASSWORDS[role.value], role=role
            ).id
        ids["other"] = create_user(
            db, username="other", password=PASSWORDS["uploader"], role=Role.uploader
        ).id
    return ids


def make_store(settings: Settings, slug: str = STORE_ID) -> None:
    """A 10 m x 8 m store with two zones."""
    zones = [
        Zone(
            id=0,
            name="Fruit",
            department="Fresh",
            color="#22aa44",
            polygon=[(0, 0), (5, 0), (5, 8), (0, 8)],
        ),
        Zone(
            id=1,
            name="Dairy",
            department="Chilled",
            color="#2244aa",
            polygon=[(5, 0), (10, 0), (10, 8), (5, 8)],
        ),
    ]
    spec = StoreSpec(slug=slug, name="Corner shop", width_m=10, height_m=8, zones=zones)
    with session_scope(settings.sqlalchemy_url) as db:
        upsert_store(db, spec=spec, stores_root=settings.stores_dir, source_dir=None)


def password_of(username: str) -> str:
    return PASSWORDS.get(username, PASSWORDS["uploader"])


def login(client: TestClient, username: str, password: str | None = None) -> str:
    """Sign the client in with its cookie; returns the CSRF token."""
    r = client.post(
        "/api/auth/login",
        json={"username": username, "password": password or password_of(username)},
    )
    assert r.status_code == 200, r.text
    return str(r.json()["csrf_token"])


def bearer(client: TestClient, admin_headers: dict[str, str], username: str) -> dict[str, str]:
    """Authorization headers with a token an admin made for username."""
    r = client.post("/api/auth/tokens", json={"username": username}, headers=admin_headers)
    assert r.status_code == 201, r.text
    return {"Authorization": f"Bearer {r.json()['token']}"}


def admin_bearer(client: TestClient) -> dict[str, str]:
    """Sign in as admin in a throwaway client and mint an admin bearer token."""
    r = client.post("/api/auth/login", json={"username": "admin", "password": PASSWORDS["admin"]})
    assert r.status_code == 200, r.text
    headers = {"X-CSRF-Token": r.json()["csrf_token"]}
    t = client.post("/api/auth/tokens", json={}, headers=headers)
    assert t.status_code == 201, t.text
    client.cookies.clear()
    return {"Authorization": f"Bearer {t.json()['token']}"}


@contextmanager
def api(settings: Settings) -> Iterator[TestClient]:
    with TestClient(create_app(settings)) as client:
        yield client
