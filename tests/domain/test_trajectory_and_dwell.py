"""One trajectory-table builder and one dwell rule: every producer and consumer agrees."""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from backend.analytics.db import AnalyticsDB
from backend.analytics.dwell import dwell
from backend.analytics.filters import AnalyticsFilters
from backend.analytics.schemas import StoreGeometry
from backend.analytics.synthetic import write_sessions
from backend.domain.dwell import MAX_POINT_GAP_S, dwell_by_zone, point_durations
from backend.domain.trajectory import POINT_SCHEMA, assign_session, points_table
from worker.sim.sessions import dwell_and_visits, simulate_shopper_sessions
from worker.sim.store import build_demo_store

START = dt.datetime(2024, 3, 4, 10, 0, tzinfo=dt.UTC)


def test_analytics_dwell_in_duckdb_equals_the_shared_rule(tmp_path: Path) -> None:
    """Generated shoppers at 0.4 fps (gaps over the 2 s cap), some frames unlocalized (-1)."""
    spec = build_demo_store()
    table = simulate_shopper_sessions(spec, 3, seed=4, fps=0.4)
    zone = table.column("zone_id").to_numpy().copy()
    rng = np.random.default_rng(0)
    zone[rng.random(len(zone)) < 0.1] = -1
    table = table.set_column(
        table.schema.get_field_index("zone_id"), "zone_id", pa.array(zone, pa.int16())
    )
    want = np.zeros(len(spec.zones))
    sid = table.column("session_id").to_numpy(zero_copy_only=False)
    for s in np.unique(sid):
        rows = sid == s
        t = table.column("t").to_numpy()[rows]
        want += dwell_by_zone(t, zone[rows], len(spec.zones))
    adb = AnalyticsDB(tmp_path / "a.duckdb")
    try:
        adb.ingest_sessions(write_sessions(table, tmp_path / "sessions"))
        got = dwell(
            adb,
            AnalyticsFilters(store_id=spec.slug),
            StoreGeometry.from_spec(spec),
            min_visit_s=0.0,
        )
    finally:
        adb.close()
    by_zone = {r.zone_id: r.total_s for r in got.zones}
    assert -1 not in by_zone  # "no zone" is not a zone of the dwell table
    np.testing.assert_allclose([by_zone[z.id] for z in spec.zones], want, atol=1e-6)
    assert want.sum() > 0
    assert got.total_s == pytest.approx(want.sum(), abs=1e-6)


def test_time_in_no_zone_counts_for_no_zone() -> None:
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    zone = np.array([0, -1, -1, 1, 1])
    d = dwell_by_zone(t, zone, 2, end=5.0, max_gap_s=None)  # used to crash in bincount
    np.testing.assert_allclose(d, [1.0, 2.0])
    ground_truth, _ = dwell_and_visits(zone, t, 5.0, {0: "a", 1: "b"})
    assert [(z["zone_id"], z["seconds"]) for z in ground_truth["zones"]] == [(0, 1.0), (1, 2.0)]
    # Analytics' variant: gaps capped, the last point holds nothing.
    np.testing.assert_allclose(
        point_durations(np.array([0.0, 0.5, 9.0, 9.5])), [0.5, MAX_POINT_GAP_S, 0.5, 0.0]
    )


def test_the_ground_truth_dwell_file_adds_up_to_the_session() -> None:
    spec = build_demo_store()
    table = simulate_shopper_sessions(spec, 1, seed=1, fps=1.0)
    t = table.column("t").to_numpy()
    end = float(t[-1]) + 1.0
    gt, visits = dwell_and_visits(table.column("zone_id").to_numpy(), t, end, {})
    assert sum(z["seconds"] for z in gt["zones"]) == pytest.approx(end, abs=0.01)
    assert visits[-1]["exit_t"] == pytest.approx(end)


def test_localized_rows_and_simulated_rows_come_out_of_one_builder() -> None:
    """The localizer's table (no session yet) stamped by the job equals a table built whole."""
    n = 50
    rng = np.random.default_rng(3)
    xy = rng.uniform(0, 20, (n, 2))
    uv = rng.normal(size=(n, 2)) * 3.0
    uv[0] = (-2.0, 0.0)  # heading exactly -180 degrees is written as +180
    t = np.arange(n) / 3.0 + 1e-7
    kw = {"store_id": "demo", "t": t, "xy": xy, "uv": uv, "zone_id": np.zeros(n)}
    partial = points_table(**kw, source="localized")
    assert partial.column("session_id").null_count == n
    stamped = assign_session(
        partial, session_id="s1", store_id="demo", start=START.replace(tzinfo=None), source="x"
    )
    whole = points_table(**kw, source="x", session_id="s1", start=START)
    assert stamped.schema == whole.schema == POINT_SCHEMA
    assert stamped.equals(whole)
    ts = whole.column("ts").to_pylist()
    assert ts[3] == START + dt.timedelta(seconds=1)  # rounded to the microsecond, UTC
    np.testing.assert_allclose(np.hypot(whole["u"].to_numpy(), whole["v"].to_numpy()), 1, 1e-6)
    assert whole.column("heading_deg")[0].as_py() == 180.0
