"""Shared fixtures: isolated settings, SQLite and PostgreSQL metadata DBs, the app."""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy import create_engine, text

from backend.core.settings import Settings, get_settings
from backend.db.migrate import upgrade

PG_ADMIN_URL = os.environ.get(
    "EGOCART_TEST_PG", "postgresql+psycopg://postgres@127.0.0.1:5432/postgres"
)
REPO = Path(__file__).resolve().parents[1]


# `make test` runs the suite on both cores (pytest-xdist, `--dist loadgroup`). Tests are handed
# out one by one, which balances the two workers; each worker builds the session and module
# fixtures it needs, and the costly cached artefacts (the tiny store and its model) are built
# once under a file lock (tests/browser/stack.py). Two folders stay on one worker each:
# tests/sim, whose tiny store and layouts' stores are rendered by fixtures (about 30 s and 80 s)
# that a second worker would render again, and tests/browser, whose stories are told on one
# running stack (the API, a worker and the simulated week, about 2 min to set up).
SHARED_FOLDERS = ("sim", "browser")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        rel = Path(str(item.path)).resolve().relative_to(REPO / "tests")
        if rel.parts[0] in SHARED_FOLDERS:
            item.add_marker(pytest.mark.xdist_group(rel.parts[0]))


@pytest.fixture(autouse=True)
def _clear_settings_cache() -> Iterator[None]:
    get_settings.cache_clear()
    yield
    get_settings.cache_clear()


@pytest.fixture
def pg_url() -> Iterator[str]:
    """A fresh PostgreSQL database for one test, dropped afterwards."""
    name = f"egocart_test_{uuid.uuid4().hex[:10]}"
    admin = create_engine(PG_ADMIN_URL, isolation_level="AUTOCOMMIT")
    with admin.connect() as conn:
        conn.execute(text(f'CREATE DATABASE "{name}"'))
    url = PG_ADMIN_URL.rsplit("/", 1)[0] + f"/{name}"
    try:
        yield url
    finally:
        from backend.db.session import engine_for, session_factory

        session_factory.cache_clear()
        engine_for.cache_clear()
        with admin.connect() as conn:
            conn.execute(
                text("SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE datname = :n"),
                {"n": name},
            )
            conn.execute(text(f'DROP DATABASE IF EXISTS "{name}"'))
        admin.dispose()


def make_settings(data_dir: Path, database_url: str = "", **overrides: object) -> Settings:
    env = {
        "data_dir": data_dir,
        "database_url": database_url,
        "job_lease_seconds": 2.0,
        "job_heartbeat_seconds": 0.3,
        "job_backoff_seconds": 0.1,
        "job_poll_seconds": 0.1,
        "ingest_poll_seconds": 0.2,
        "environment": "test",
        # most tests upload to stores without a model and watch the job fail; the refusal up
        # front is tested on its own (tests/mapping/test_upload_needs_model.py)
        "upload_requires_model": False,
    }
    env.update(overrides)
    s = Settings(**env)  # type: ignore[arg-type]
    s.ensure_dirs()
    return s


def settings_env(settings: Settings) -> dict[str, str]:
    """Environment variables that give a child process the same settings."""
    env = dict(os.environ)
    env.update(
        {
            "EGOCART_DATA_DIR": str(settings.data_dir),
            "DATABASE_URL": settings.database_url,
            "EGOCART_JOB_LEASE_SECONDS": str(settings.job_lease_seconds),
            "EGOCART_JOB_HEARTBEAT_SECONDS": str(settings.job_heartbeat_seconds),
            "EGOCART_JOB_BACKOFF_SECONDS": str(settings.job_backoff_seconds),
            "EGOCART_JOB_POLL_SECONDS": str(settings.job_poll_seconds),
            "EGOCART_JOB_HANDLERS": settings.job_handlers,
            "EGOCART_ENVIRONMENT": "test",
            "EGOCART_UPLOAD_REQUIRES_MODEL": "0" if not settings.upload_requires_model else "1",
            "PYTHONPATH": str(REPO),
        }
    )
    return env


@pytest.fixture
def settings(tmp_path: Path) -> Settings:
    """Embedded default (SQLite + DuckDB + files) in a temp folder, migrated."""
    s = make_settings(tmp_path / "data")
    upgrade(s.sqlalchemy_url)
    return s
