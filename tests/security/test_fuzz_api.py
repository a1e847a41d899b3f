"""Schemathesis fuzzes every operation in /api/openapi.json as an admin: no answer is a 5xx."""

from __future__ import annotations

import contextlib
from collections import Counter
from pathlib import Path
from typing import Any

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis import GenerationMode
from schemathesis.checks import not_a_server_error
from schemathesis.core.result import Ok

from backend.accounts import tokens
from backend.accounts.models import Role, User
from backend.accounts.service import create_user
from backend.api.main import create_app
from backend.core.settings import Settings
from backend.db.migrate import upgrade
from backend.db.session import session_scope
from backend.videos.service import accept_local_file
from tests.accounts.helpers import STORE_ID, admin_bearer, api, bearer, make_store, make_users
from tests.conftest import make_settings
from tests.support.videos import write_video

# Examples per operation: the whole file stays well under 3 minutes on 2 cores.
EXAMPLES = 25


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def fuzz_settings(request: pytest.FixtureRequest, tmp_path: Path) -> Settings:
    """A store with one uploaded video (its job and session) for the fuzzer to find."""
    root = tmp_path
    url = request.getfixturevalue("pg_url") if request.param == "postgres" else ""
    s = make_settings(root / "data", url)
    upgrade(s.sqlalchemy_url)
    make_store(s)
    with session_scope(s.sqlalchemy_url) as db:
        create_user(db, username="fuzz-admin", password="fuzz-admin-pass", role=Role.admin)
        accept_local_file(
            db,
            settings=s,
            path=write_video(root / "aisle.mp4", frames=12),
            store_id=STORE_ID,
            recorded_at=None,
        )
    return s


def _admin_headers(s: Settings) -> dict[str, str]:
    """A fresh admin token per example: a fuzzed PATCH /api/users may demote or lock the admin."""
    with session_scope(s.sqlalchemy_url) as db:
        admin = db.query(User).filter(User.username == "fuzz-admin").one()
        admin.role, admin.is_active = Role.admin.value, True
        db.flush()
        token, _ = tokens.issue(s.secret_key, admin, "bearer", 3600)
    return {"Authorization": f"Bearer {token}"}


def _fuzz(op: Any, mode: GenerationMode, s: Settings, statuses: Counter[int]) -> list[str]:
    """Run one operation's examples; every exception (a failed check, an app crash) is recorded."""
    failures: list[str] = []

    @given(case=op.as_strategy(generation_mode=mode))
    @settings(
        max_examples=EXAMPLES,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    def run(case: Any) -> None:
        try:
            response = case.call_and_validate(
                headers=_admin_headers(s), checks=[not_a_server_error]
            )
            statuses[response.status_code] += 1
        except Exception as exc:
            failures.append(f"{op.label} [{mode.value}]: {type(exc).__name__}: {str(exc)[:800]}")

    with contextlib.suppress(Unsatisfiable):  # nothing to make invalid (no parameters, no body)
        run()
    return failures


@pytest.mark.timeout(600)
def test_no_operation_answers_with_a_server_error(fuzz_settings: Settings) -> None:
    schema = schemathesis.openapi.from_asgi("/api/openapi.json", create_app(fuzz_settings))
    results = list(schema.get_all_operations())
    broken = [r for r in results if not isinstance(r, Ok)]
    assert broken == [], "schemathesis could not read some operations"
    operations = [r.ok() for r in results if isinstance(r, Ok)]
    assert len(operations) >= 30
    statuses: Counter[int] = Counter()
    failures: list[str] = []
    for op in operations:
        for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE):
            failures += _fuzz(op, mode, fuzz_settings, statuses)
    print("statuses:", dict(sorted(statuses.items())))
    assert failures == [], "\n\n".join(failures)
    # The fuzzer got past sign-in: most answers are real ones, not 401/403.
    assert statuses.total() >= len(operations) * 10
    assert statuses[401] + statuses[403] < statuses.total() / 4, statuses
    assert statuses[200] + statuses[201] + statuses[204] > 0


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def any_db(request: pytest.FixtureRequest, tmp_path: Path) -> Settings:
    url = request.getfixturevalue("pg_url") if request.param == "postgres" else ""
    s = make_settings(tmp_path / "data", url)
    upgrade(s.sqlalchemy_url)
    make_users(s)
    make_store(s)
    return s


def test_inputs_the_database_cannot_hold_are_refused_not_crashed(any_db: Settings) -> None:
    """Found by the fuzzer: 20-digit ids overflowed the driver, NUL characters broke PostgreSQL."""
    huge = "99999999999999999999"
    with api(any_db) as client:
        admin = admin_bearer(client)
        uploader = bearer(client, admin, "uploader")
        for headers in (admin, uploader):
            for id_ in (huge, str(2**31)):
                assert client.get(f"/api/jobs/{id_}", headers=headers).status_code == 422
                assert client.post(f"/api/jobs/{id_}/cancel", headers=headers).status_code == 422
        assert client.patch(f"/api/users/{huge}", json={}, headers=admin).status_code == 422
        assert client.get(f"/api/sessions?offset={huge}", headers=admin).status_code == 422
        nul = client.get("/api/analytics/dwell", params={"store_id": "corner\x00"}, headers=admin)
        assert nul.status_code == 422 and "NUL" in nul.json()["detail"]
        assert client.get("/api/sessions/a%00b", headers=uploader).status_code == 422
        login = client.post("/api/auth/login", json={"username": "ad\x00min", "password": "x" * 8})
        assert login.status_code == 401
        token = client.post("/api/auth/tokens", json={"username": "a\x00"}, headers=admin)
        assert token.status_code == 404
        upload = client.post(
            "/api/videos",
            files={"file": ("a.mp4", b"\x00\x00\x00\x18ftypmp42", "video/mp4")},
            data={"store_id": "cor\x00ner"},
            headers=uploader,
        )
        assert upload.status_code == 422 and "NUL" in upload.json()["detail"]
        assert list(any_db.uploads_tmp_dir.iterdir()) == []
