"""Log in as an admin in API tests (works before and after accounts are enforced)."""

from __future__ import annotations

from fastapi.testclient import TestClient

from backend.accounts.models import Role
from backend.accounts.service import create_user, get_user_by_name
from backend.core.settings import Settings
from backend.db.session import session_scope

ADMIN = ("test-admin", "test-admin-password")


def login_admin(client: TestClient, settings: Settings) -> dict[str, str]:
    """Create the admin if needed, log in, and return the headers unsafe requests need."""
    with session_scope(settings.sqlalchemy_url) as db:
        if get_user_by_name(db, ADMIN[0]) is None:
            create_user(db, username=ADMIN[0], password=ADMIN[1], role=Role.admin)
    r = client.post("/api/auth/login", json={"username": ADMIN[0], "password": ADMIN[1]})
    if r.status_code == 404:
        return {}
    assert r.status_code == 200, r.text
    return {"X-CSRF-Token": r.json()["csrf_token"]}
