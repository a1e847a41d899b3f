"""A tiny demo store generated once per test session (the tiny preset runs in well under 30 s)."""

from __future__ import annotations

from pathlib import Path

import pytest

from worker.sim.generate import generate
from worker.sim.render import Renderer
from worker.sim.store import build_demo_store


@pytest.fixture(scope="session")
def tiny_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("tiny") / "store"
    generate(out, seed=7, preset="tiny")
    return out


@pytest.fixture(scope="session")
def renderer() -> Renderer:
    return Renderer(build_demo_store(), 321, 241)
