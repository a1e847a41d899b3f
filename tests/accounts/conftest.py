"""Fixtures: migrated settings with one user per role, and the API client."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from fastapi.testclient import TestClient

from backend.core.settings import Settings
from tests.accounts.helpers import api, make_store, make_users


@pytest.fixture
def users(settings: Settings) -> dict[str, int]:
    ids = make_users(settings)
    make_store(settings)
    return ids


@pytest.fixture
def client(settings: Settings, users: dict[str, int]) -> Iterator[TestClient]:
    with api(settings) as c:
        yield c
