"""Fixtures: one user per role, a store, and real uploads by two different uploaders."""

from __future__ import annotations

from pathlib import Path

import pytest

from backend.core.settings import Settings
from tests.accounts.helpers import make_store, make_users


@pytest.fixture
def users(settings: Settings) -> dict[str, int]:
    ids = make_users(settings)
    make_store(settings)
    return ids


@pytest.fixture
def hostile_dir(tmp_path: Path) -> Path:
    """tests/fixtures/hostile lives here: generated per run, never committed."""
    d = tmp_path / "fixtures" / "hostile"
    d.mkdir(parents=True)
    return d
