"""The schema is built only by Alembic migrations and matches the models exactly."""

from __future__ import annotations

from pathlib import Path

import pytest
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import create_engine, inspect

from backend.db.migrate import upgrade
from backend.db.models import Base


def _diff(url: str) -> list[object]:
    engine = create_engine(url)
    with engine.connect() as conn:
        ctx = MigrationContext.configure(conn, opts={"compare_type": True})
        diff = compare_metadata(ctx, Base.metadata)
    engine.dispose()
    return diff


def _tables(url: str) -> set[str]:
    engine = create_engine(url)
    names = set(inspect(engine).get_table_names())
    engine.dispose()
    return names


EXPECTED = {
    "stores",
    "zones",
    "videos",
    "jobs",
    "sessions",
    "model_versions",
    "mapping_videos",
    "users",
    "alembic_version",
}


def test_sqlite_migrations_match_models(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'm.db'}"
    upgrade(url)
    assert _tables(url) == EXPECTED
    assert _diff(url) == []


@pytest.mark.postgres
def test_postgres_migrations_match_models(pg_url: str) -> None:
    upgrade(pg_url)
    assert _tables(pg_url) == EXPECTED
    assert _diff(pg_url) == []


def test_migrate_command_creates_the_database(tmp_path: Path) -> None:
    from click.testing import CliRunner

    from backend.cli import main

    env = {"EGOCART_DATA_DIR": str(tmp_path / "d"), "DATABASE_URL": ""}
    result = CliRunner().invoke(main, ["migrate"], env=env)
    assert result.exit_code == 0, result.output
    assert _tables(f"sqlite:///{tmp_path / 'd' / 'egocart.db'}") == EXPECTED
