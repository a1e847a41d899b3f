"""Every DuckDB view equals the straightforward pandas implementation on random trajectories.

Random stores, sampling rates (3 and 10 fps mixed), noise that makes zones flicker, irregular
sampling, gaps over the duration cap, and random filters (dates, hours, weekdays, sources,
sessions) and thresholds.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass
from datetime import date, timedelta
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from backend.analytics import reference as ref
from backend.analytics.db import AnalyticsDB
from backend.analytics.dwell import dwell
from backend.analytics.filters import AnalyticsFilters
from backend.analytics.heatmap import Metric, heatmap, heatmap_cells
from backend.analytics.occupancy import occupancy
from backend.analytics.schemas import StoreGeometry
from backend.analytics.stops import stops
from backend.analytics.synthetic import GridStore, synthetic_points, write_sessions
from backend.analytics.transitions import transitions

START = date(2026, 3, 2)
SETTINGS = settings(
    max_examples=12,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


@dataclass
class World:
    db: AnalyticsDB
    points: pd.DataFrame
    geometry: StoreGeometry
    filters: AnalyticsFilters
    min_visit_s: float


@st.composite
def worlds(draw: st.DrawFn) -> dict:
    nx, ny = draw(st.sampled_from([(4, 4), (2, 3), (1, 2)]))
    store = GridStore(width_m=draw(st.sampled_from([12.0, 30.0])), height_m=10.0, nx=nx, ny=ny)
    n3, n10 = draw(st.integers(0, 6)), draw(st.integers(0, 4))
    if n3 + n10 == 0:
        n3 = 1
    ids = [f"a{i:05d}" for i in range(n3)] + [f"b{i:05d}" for i in range(n10)]

    # Filters that usually keep some data (sessions start 08:00-20:00 on 7 days from START).
    def maybe(strategy: st.SearchStrategy) -> Any:
        return draw(strategy) if draw(st.integers(0, 2)) == 0 else None

    hours = maybe(st.lists(st.integers(7, 21), min_size=4, max_size=12))
    weekdays = maybe(st.lists(st.integers(1, 7), min_size=3, max_size=6))
    d0 = maybe(st.integers(0, 3))
    d1 = maybe(st.integers(2, 6))
    return {
        "store": store,
        "seed": draw(st.integers(0, 2**31 - 1)),
        "n3": n3,
        "n10": n10,
        "duration_s": draw(st.floats(60.0, 300.0)),
        "noise_m": draw(st.sampled_from([0.0, 0.3, 1.5])),
        "jitter": draw(st.sampled_from([0.0, 0.5])),
        "gap_prob": draw(st.sampled_from([0.0, 0.03])),
        "filters": AnalyticsFilters(
            store_id=store.slug,
            date_from=START + timedelta(days=d0) if d0 is not None else None,
            date_to=START + timedelta(days=d1) if d1 is not None else None,
            hours=hours,
            weekdays=weekdays,
            sources=maybe(st.sampled_from([["localized"], ["simulated"]])),
            session_ids=maybe(st.lists(st.sampled_from(ids), min_size=1, unique=True)),
            tz=draw(st.sampled_from(["UTC", "Europe/Rome", "America/New_York", "Asia/Kolkata"])),
        ),
        "min_visit_s": draw(st.sampled_from([0.0, 1.0, 5.0, 10.0, 20.0, 30.0])),
    }


def build(spec: dict, directory: Path) -> World:
    store: GridStore = spec["store"]
    common = {
        "duration_s": spec["duration_s"],
        "store": store,
        "noise_m": spec["noise_m"],
        "jitter": spec["jitter"],
        "gap_prob": spec["gap_prob"],
        "days": 7,
    }
    tables = []
    if spec["n3"]:
        tables.append(
            synthetic_points(
                spec["n3"], fps=3.0, seed=spec["seed"], sources=("localized",), prefix="a", **common
            )
        )
    if spec["n10"]:
        tables.append(
            synthetic_points(
                spec["n10"],
                fps=10.0,
                seed=spec["seed"] + 1,
                sources=("simulated",),
                prefix="b",
                **common,
            )
        )
    db = AnalyticsDB(directory / "analytics.duckdb")
    items = []
    for table in tables:
        items += write_sessions(table, directory / "parquet")
    db.ingest_sessions(items)
    points = ref.prepare(pa.concat_tables(tables).to_pandas())
    return World(
        db, points, StoreGeometry.from_spec(store.spec()), spec["filters"], spec["min_visit_s"]
    )


def close(a: float | None, b: Any) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return math.isclose(a, float(b), rel_tol=1e-9, abs_tol=1e-9)


@SETTINGS
@given(worlds())
def test_dwell_per_zone_matches_pandas(spec: dict) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        w = build(spec, Path(tmp))
        got = dwell(w.db, w.filters, w.geometry, min_visit_s=w.min_visit_s)
        want = ref.dwell(w.points, w.filters, w.min_visit_s)
        assert got.sessions == ref.active_sessions(w.points, w.filters)
        for row in got.zones:
            if row.zone_id not in want.index:
                assert row.visits == 0 and row.total_s == 0
                continue
            exp = want.loc[row.zone_id]
            assert row.visits == exp["visits"]
            assert row.sessions == exp["sessions"]
            assert close(row.total_s, exp["total_s"])
            assert close(row.share_of_time, exp["share_of_time"])
            assert close(row.mean_visit_s, exp["mean_visit_s"])
            assert close(row.median_visit_s, exp["median_visit_s"])
            assert close(row.reach, exp["reach"])
        assert sum(r.visits for r in got.zones) == want["visits"].sum()
        event("some visits" if len(want) else "no visits in the filter")
        w.db.close()


@SETTINGS
@given(worlds())
def test_transitions_match_pandas(spec: dict) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        w = build(spec, Path(tmp))
        got = transitions(w.db, w.filters, w.geometry, min_visit_s=w.min_visit_s)
        moves, entries, exits = ref.transitions(w.points, w.filters, w.min_visit_s)
        assert {(t.from_zone, t.to_zone): t.count for t in got.transitions} == moves
        assert {z.zone_id: z.count for z in got.entries} == entries
        assert {z.zone_id: z.count for z in got.exits} == exits
        assert all(t.from_zone != t.to_zone for t in got.transitions)
        event("some transitions" if moves else "no transitions")
        for row in got.probabilities:
            assert sum(row) == 0 or math.isclose(sum(row), 1.0)
        w.db.close()


@SETTINGS
@given(
    worlds(),
    st.sampled_from([0.5, 1.0, 2.0, 0.8, 3.0, 1.5, 0.75]),
    st.sampled_from(["occupancy", "visits"]),
    st.booleans(),
)
def test_heatmap_cells_match_pandas(
    spec: dict, cell_m: float, metric: Metric, unique: bool
) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        w = build(spec, Path(tmp))
        got = {
            (ix, iy): v
            for ix, iy, v in heatmap_cells(
                w.db,
                w.filters,
                cell_m=cell_m,
                metric=metric,
                unique_sessions=unique,  # type: ignore[arg-type]
            )
            if v != 0
        }
        want = {
            k: v
            for k, v in ref.heatmap(
                w.points, w.filters, cell_m=cell_m, metric=metric, unique_sessions=unique
            ).items()
            if v != 0
        }
        assert got.keys() == want.keys()
        event("some cells" if want else "empty map")
        assert all(close(got[k], want[k]) for k in got)
        grid = heatmap(
            w.db,
            w.filters,
            w.geometry,
            cell_m=cell_m,
            metric=metric,
            normalize="percent",
        )
        inside = sum(v for (ix, iy), v in want.items() if 0 <= ix < grid.nx and 0 <= iy < grid.ny)
        assert (grid.total == 0) if inside == 0 else math.isclose(grid.total, 100.0)
        w.db.close()


@SETTINGS
@given(worlds())
def test_occupancy_matches_pandas(spec: dict) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        w = build(spec, Path(tmp))
        got = occupancy(w.db, w.filters, w.geometry)
        want = ref.occupancy(w.points, w.filters)
        for rows, key in ((got.by_hour, "hod"), (got.by_weekday, "dow")):
            exp = want[key]
            for r in rows:
                if r.key in exp.index:
                    assert r.sessions == exp.loc[r.key, "sessions"]
                    assert close(r.cart_hours, exp.loc[r.key, "cart_hours"])
                    assert close(r.dwell_s, exp.loc[r.key, "dwell_s"])
                else:
                    assert r.sessions == 0
        for dow, hod, n in want["dow_hod"].reset_index().itertuples(index=False):
            assert got.weekday_hour_sessions[int(dow) - 1][int(hod)] == n
        zone_hod = want["zone_hod"]["dur_s"]
        for i, zid in enumerate(got.zone_ids):
            for hod in range(24):
                exp_s = float(zone_hod.get((zid, hod), 0.0))
                assert close(got.zone_hour_dwell_s[i][hod], exp_s)
        w.db.close()


@SETTINGS
@given(worlds(), st.sampled_from([0.0, 3.0, 10.0]))
def test_stops_match_pandas(spec: dict, min_stop_s: float) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        w = build(spec, Path(tmp))
        got = stops(w.db, w.filters, w.geometry, min_stop_s=min_stop_s)
        want = ref.stops(w.points, w.filters, min_stop_s)
        for row in got.zones:
            if row.zone_id not in want.index:
                assert row.stops == 0
                continue
            exp = want.loc[row.zone_id]
            event("some stops")
            assert row.stops == exp["stops"]
            assert row.sessions == exp["sessions"]
            assert close(row.stop_s, exp["stop_s"])
            assert close(row.median_stop_s, exp["median_stop_s"])
        assert got.total_stops == int(want["stops"].sum()) if len(want) else got.total_stops == 0
        w.db.close()


def test_random_world_is_not_degenerate(tmp_path: Path) -> None:
    """The generator makes the situations the properties are about: flicker, stops, gaps."""
    spec = {
        "store": GridStore(),
        "seed": 3,
        "n3": 3,
        "n10": 2,
        "duration_s": 300.0,
        "noise_m": 0.3,
        "jitter": 0.5,
        "gap_prob": 0.03,
        "filters": AnalyticsFilters(store_id="synthetic"),
        "min_visit_s": 5.0,
    }
    w = build(spec, tmp_path)
    runs = ref.runs(w.points)
    assert (runs["duration_s"] < 5.0).sum() > 10  # pass-throughs to drop
    assert (w.points["t"].diff() > 2.0).sum() > 0  # gaps over the cap
    assert w.points["still"].mean() > 0.1 and (~w.points["still"]).mean() > 0.1
    assert np.isclose(w.points["dur_s"].max(), 2.0)
    w.db.close()


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.integers(0, 2**31 - 1),
    st.lists(st.integers(0, 23), min_size=1, max_size=8),
    st.sampled_from([0.5, 1.0, 2.0]),
    st.sampled_from(["occupancy", "visits"]),
    st.sampled_from(["UTC", "Asia/Kolkata"]),
)
def test_unique_heatmap_of_sessions_over_several_hours_matches_pandas(
    seed: int, hours: list[int], cell_m: float, metric: Metric, tz: str
) -> None:
    """Sessions of 3-5 hours revisit cells in later hours: each counts once, in its first
    hour inside the filter (the `seen_before` / `entered_before` hour masks)."""
    store = GridStore(width_m=6.0, height_m=4.0, nx=2, ny=2)
    table = pa.concat_tables(
        [
            synthetic_points(
                3, duration_s=dur, fps=0.5, seed=seed + k, store=store, prefix=f"h{k}-", days=2
            )
            for k, dur in enumerate((3 * 3600.0, 5 * 3600.0))
        ]
    )
    f = AnalyticsFilters(store_id=store.slug, hours=hours, tz=tz)
    with tempfile.TemporaryDirectory() as tmp:
        db = AnalyticsDB(Path(tmp) / "analytics.duckdb")
        db.ingest_sessions(write_sessions(table, Path(tmp) / "parquet"))
        points = ref.prepare(table.to_pandas())
        got = {
            (ix, iy): v
            for ix, iy, v in heatmap_cells(
                db, f, cell_m=cell_m, metric=metric, unique_sessions=True
            )
            if v
        }
        want = {
            k: v
            for k, v in ref.heatmap(
                points, f, cell_m=cell_m, metric=metric, unique_sessions=True
            ).items()
            if v
        }
        with db.cursor() as cur:
            (revisits,) = cur.execute(
                "SELECT count(*) FROM cells WHERE seen_before <> 0"
            ).fetchone()
        db.close()
    assert revisits > 0
    assert got == want
