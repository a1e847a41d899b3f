"""One rendered mapping trip for the whole mapping test session (about 10 s to render)."""

from __future__ import annotations

from pathlib import Path

import pytest

from worker.mapping.synth import render_mapping_run
from worker.sim.store import build_demo_store

LEGS = [[(1.45, 10.0)], [(4.05, 10.0), (4.05, 5.0)]]  # up a produce lane, across, back down


@pytest.fixture(scope="session")
def mapping_dir(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(store folder with store.json and mapping/trip-00.mp4 + depth, hidden ground-truth folder)."""
    root = tmp_path_factory.mktemp("onboard")
    spec = build_demo_store()
    store = root / "store"
    store.mkdir()
    spec.dump(store / "store.json")
    render_mapping_run(spec, store / "mapping", root / "hidden", "trip-00", LEGS)
    return store, root / "hidden"
