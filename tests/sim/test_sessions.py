"""A week of simulated shoppers for the dashboards, without rendering video."""

from __future__ import annotations

import datetime as dt

import numpy as np

from backend.domain.trajectory import POINT_SCHEMA
from worker.sim import geometry
from worker.sim.sessions import simulate_shopper_sessions
from worker.sim.store import build_demo_store, occupancy_grid


def test_a_week_of_shoppers() -> None:
    spec = build_demo_store()
    table = simulate_shopper_sessions(
        spec, 40, seed=3, start_date=dt.date(2024, 3, 4), days=7, fps=1.0
    )
    assert table.schema.equals(POINT_SCHEMA)
    df = table.to_pandas()
    assert df["session_id"].nunique() == 40
    assert set(df["source"]) == {"simulated"}
    assert not geometry.blocked(spec, df["x"].to_numpy(), df["y"].to_numpy(), 0.2).any()
    hours = df.groupby("session_id")["ts"].min().dt.hour
    assert hours.min() >= 8 and df["ts"].max().hour < 21
    assert df.groupby("session_id")["ts"].min().dt.date.nunique() >= 4
    per = df.groupby("session_id")
    assert per["zone_id"].nunique().min() >= 3  # entrance area plus at least two departments
    assert (per["t"].max() > 120).all()
    norm = np.hypot(df["u"], df["v"])
    assert np.allclose(norm, 1.0, atol=1e-5)
    again = simulate_shopper_sessions(
        spec, 40, seed=3, start_date=dt.date(2024, 3, 4), days=7, fps=1.0
    )
    assert again.equals(table)


def test_occupancy_grid_marks_shelves_and_leaves_aisles_free() -> None:
    spec = build_demo_store()
    occ = occupancy_grid(spec, 0.1)
    grid = geometry.Grid.for_spec(spec, 0.1)
    iy, ix = grid.index(np.array([11.2, 12.8]), np.array([8.0, 8.0]))
    assert occ[iy[0], ix[0]] and not occ[iy[1], ix[1]]
    assert 0.15 < occ.mean() < 0.4
