"""Signing in: argon2 hashes, cookie flags, CSRF double submit, bearer tokens, revocation, rate limit."""

from __future__ import annotations

from pathlib import Path

from click.testing import CliRunner
from fastapi.testclient import TestClient
from sqlalchemy import select

from backend.accounts.models import User
from backend.core.settings import Settings
from backend.db.session import session_scope
from tests.accounts.helpers import PASSWORDS, admin_bearer, api, bearer, login
from tests.conftest import make_settings


def _cookie_headers(response_headers: list[str], name: str) -> str:
    (line,) = [h for h in response_headers if h.startswith(f"{name}=")]
    return line.lower()


def test_passwords_are_stored_as_argon2id_hashes(settings: Settings, users: dict[str, int]) -> None:
    with session_scope(settings.sqlalchemy_url) as db:
        hashes = list(db.execute(select(User.password_hash)).scalars())
    assert hashes and all(h.startswith("$argon2id$") for h in hashes)
    assert not any(p in h for h in hashes for p in PASSWORDS.values())


def test_login_sets_httponly_lax_session_and_readable_csrf_cookie(client: TestClient) -> None:
    r = client.post(
        "/api/auth/login", json={"username": "analyst", "password": PASSWORDS["analyst"]}
    )
    assert r.status_code == 200
    body = r.json()
    assert body["user"]["username"] == "analyst" and body["user"]["role"] == "analyst"
    cookies = r.headers.get_list("set-cookie")
    session = _cookie_headers(cookies, "egocart_session")
    csrf = _cookie_headers(cookies, "egocart_csrf")
    assert "httponly" in session and "samesite=lax" in session and "max-age=" in session
    assert "httponly" not in csrf and "samesite=lax" in csrf
    assert "secure" not in session, "plain http in development: a Secure cookie would be dropped"
    assert client.cookies["egocart_csrf"] == body["csrf_token"]
    assert client.get("/api/auth/me").json() == body["user"]


def test_cookies_are_secure_behind_https(settings: Settings, users: dict[str, int]) -> None:
    with api(settings) as c:
        c.base_url = c.base_url.copy_with(scheme="https")  # type: ignore[assignment]
        r = c.post("/api/auth/login", json={"username": "admin", "password": PASSWORDS["admin"]})
        assert "secure" in _cookie_headers(r.headers.get_list("set-cookie"), "egocart_session")
    forced = settings.model_copy(update={"cookie_secure": True})
    with api(forced) as c:
        r = c.post("/api/auth/login", json={"username": "admin", "password": PASSWORDS["admin"]})
        assert "secure" in _cookie_headers(r.headers.get_list("set-cookie"), "egocart_csrf")


def test_bad_credentials_get_one_generic_401(client: TestClient) -> None:
    wrong = client.post("/api/auth/login", json={"username": "admin", "password": "not-it-123"})
    nobody = client.post("/api/auth/login", json={"username": "ghost", "password": "not-it-123"})
    assert wrong.status_code == nobody.status_code == 401
    assert wrong.json() == nobody.json() == {"detail": "wrong username or password"}
    assert "egocart_session" not in client.cookies
    assert client.get("/api/auth/me").status_code == 401


def test_unsafe_cookie_requests_need_the_csrf_header(
    client: TestClient, users: dict[str, int]
) -> None:
    token = login(client, "uploader")
    cancel = "/api/jobs/999/cancel"
    missing = client.post(cancel)
    wrong = client.post(cancel, headers={"X-CSRF-Token": "0" * 40})
    assert missing.status_code == wrong.status_code == 403
    assert missing.json()["detail"] == "CSRF token missing or wrong"
    assert client.post(cancel, headers={"X-CSRF-Token": token}).status_code == 404
    # Safe methods need no header.
    assert client.get("/api/jobs").status_code == 200


def test_a_csrf_pair_from_another_session_is_refused(
    settings: Settings, client: TestClient
) -> None:
    login(client, "uploader")
    with api(settings) as attacker:
        their = login(attacker, "other")
    # An attacker who can plant cookies plants their own valid pair: it is not bound to this session.
    client.cookies.set("egocart_csrf", their)
    r = client.post("/api/jobs/1/cancel", headers={"X-CSRF-Token": their})
    assert r.status_code == 403


def test_logout_ends_the_session_even_for_a_copied_cookie(client: TestClient) -> None:
    token = login(client, "manager")
    stolen = client.cookies["egocart_session"]
    assert client.post("/api/auth/logout", headers={"X-CSRF-Token": token}).status_code == 204
    assert client.get("/api/auth/me").status_code == 401
    client.cookies.set("egocart_session", stolen)
    assert client.get("/api/auth/me").status_code == 401


def test_admin_mints_bearer_tokens_that_skip_csrf_and_die_with_the_account(
    client: TestClient, users: dict[str, int]
) -> None:
    admin = admin_bearer(client)
    up = bearer(client, admin, "uploader")
    assert client.get("/api/auth/me", headers=up).json()["username"] == "uploader"
    # Bearer requests carry no cookie, so there is nothing to forge: no CSRF header needed.
    assert client.post("/api/jobs/999/cancel", headers=up).status_code == 404
    tampered = {"Authorization": up["Authorization"][:-2] + "xx"}
    assert client.get("/api/auth/me", headers=tampered).status_code == 401
    assert (
        client.get("/api/auth/me", headers={"Authorization": "Basic YWRtaW46eA=="}).status_code
        == 401
    )
    # Only admins mint tokens.
    assert client.post("/api/auth/tokens", json={}, headers=up).status_code == 403
    off = client.patch(f"/api/users/{users['uploader']}", json={"is_active": False}, headers=admin)
    assert off.status_code == 200 and off.json()["is_active"] is False
    assert client.get("/api/auth/me", headers=up).status_code == 401
    r = client.post(
        "/api/auth/login", json={"username": "uploader", "password": PASSWORDS["uploader"]}
    )
    assert r.status_code == 401


def test_password_change_signs_the_user_out_everywhere(
    client: TestClient, users: dict[str, int], settings: Settings
) -> None:
    admin = admin_bearer(client)
    with api(settings) as browser:
        login(browser, "analyst")
        assert browser.get("/api/auth/me").status_code == 200
        r = client.patch(
            f"/api/users/{users['analyst']}", json={"password": "a-new-password"}, headers=admin
        )
        assert r.status_code == 200
        assert browser.get("/api/auth/me").status_code == 401
        login(browser, "analyst", "a-new-password")
        assert browser.get("/api/auth/me").json()["role"] == "analyst"


def test_admin_manages_users_but_cannot_remove_the_last_admin(
    client: TestClient, users: dict[str, int]
) -> None:
    admin = admin_bearer(client)
    made = client.post(
        "/api/users",
        json={"username": "night.shift", "password": "long-enough-1", "role": "uploader"},
        headers=admin,
    )
    assert made.status_code == 201 and made.json()["role"] == "uploader"
    again = client.post(
        "/api/users",
        json={"username": "night.shift", "password": "long-enough-1", "role": "uploader"},
        headers=admin,
    )
    assert again.status_code == 409
    short = client.post(
        "/api/users", json={"username": "x", "password": "short", "role": "manager"}, headers=admin
    )
    assert short.status_code == 422
    names = {u["username"] for u in client.get("/api/users", headers=admin).json()}
    assert {"admin", "manager", "analyst", "uploader", "other", "night.shift"} <= names
    last = client.patch(f"/api/users/{users['admin']}", json={"role": "manager"}, headers=admin)
    assert last.status_code == 409 and "last active admin" in last.json()["detail"]
    promoted = client.patch(f"/api/users/{users['manager']}", json={"role": "admin"}, headers=admin)
    assert promoted.json()["role"] == "admin"
    assert (
        client.patch(
            f"/api/users/{users['admin']}", json={"role": "manager"}, headers=admin
        ).status_code
        == 200
    )


def test_login_is_rate_limited_per_user_and_address(client: TestClient) -> None:
    codes = [
        client.post(
            "/api/auth/login", json={"username": "admin", "password": f"guess-{i:04d}"}
        ).status_code
        for i in range(6)
    ]
    assert codes == [401] * 5 + [429]
    blocked = client.post(
        "/api/auth/login", json={"username": "admin", "password": PASSWORDS["admin"]}
    )
    assert blocked.status_code == 429, "the right password must not get through while blocked"
    assert 1 <= int(blocked.headers["Retry-After"]) <= 60
    assert "try again" in blocked.json()["detail"]
    # Another account from the same address is not locked out by someone guessing admin's password.
    assert (
        client.post(
            "/api/auth/login", json={"username": "manager", "password": PASSWORDS["manager"]}
        ).status_code
        == 200
    )


def test_rate_limit_window_comes_from_settings(settings: Settings, users: dict[str, int]) -> None:
    with api(settings.model_copy(update={"login_rate_per_minute": 2})) as c:
        codes = [
            c.post(
                "/api/auth/login", json={"username": "manager", "password": "wrong-one-1"}
            ).status_code
            for _ in range(3)
        ]
    assert codes == [401, 401, 429]


def test_create_admin_command_makes_an_admin_who_can_sign_in(tmp_path: Path) -> None:
    from backend.cli import main

    data = tmp_path / "fresh"
    env = {"EGOCART_DATA_DIR": str(data), "DATABASE_URL": "", "EGOCART_ENVIRONMENT": "test"}
    result = CliRunner().invoke(
        main, ["create-admin"], input="boss\ns3cret-pass\ns3cret-pass\n", env=env
    )
    assert result.exit_code == 0, result.output
    again = CliRunner().invoke(
        main, ["create-admin"], input="boss\ns3cret-pass\ns3cret-pass\n", env=env
    )
    assert again.exit_code != 0 and "already exists" in again.output
    with api(make_settings(data)) as c:
        assert login(c, "boss", "s3cret-pass")
        assert c.get("/api/auth/me").json()["role"] == "admin"
        assert c.get("/api/users").status_code == 200


def test_demo_accounts_exist_and_each_has_its_role(settings: Settings) -> None:
    from backend.commands import _demo_accounts_text
    from backend.demo import DEMO_ACCOUNTS, ensure_demo_accounts

    ensure_demo_accounts(settings)
    ensure_demo_accounts(settings)  # idempotent
    text = "\n".join(_demo_accounts_text(settings))
    with api(settings) as c:
        for username, password, role in DEMO_ACCOUNTS:
            assert f"{username} / {password} / {role}" in text
            login(c, username, password)
            assert c.get("/api/auth/me").json()["role"] == role
            c.cookies.clear()


def test_sessions_and_tokens_expire(settings: Settings, users: dict[str, int]) -> None:
    import time

    short = settings.model_copy(update={"session_hours": 1.5 / 3600})
    with api(short) as c:
        admin = admin_bearer(c)
        r = c.post(
            "/api/auth/tokens", json={"username": "analyst", "days": 1.5 / 86400}, headers=admin
        )
        analyst = {"Authorization": f"Bearer {r.json()['token']}"}
        login(c, "manager")
        cookie = c.cookies["egocart_session"]
        assert c.get("/api/auth/me").status_code == 200
        assert c.get("/api/auth/me", headers=analyst).status_code == 200
        time.sleep(2.0)
        # The server refuses it, not just the browser forgetting it.
        c.cookies.set("egocart_session", cookie)
        assert c.get("/api/auth/me").status_code == 401
        assert c.get("/api/auth/me", headers=analyst).status_code == 401
