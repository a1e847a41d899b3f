"""Heatmaps over the store frame: time-weighted occupancy or cell entries, on a metre grid.

Cell sizes in `CELL_SIZES_M` read the per-session cell counts made at ingest (fast); occupancy
on a whole multiple of one of them (1.5, 3, 4 m, ...) adds those cells up; any other size or
metric is computed from the points (exact, slower). With `unique_sessions` a session counts at
most once per cell, so a parked cart does not saturate the map.
"""

from __future__ import annotations

import math
from typing import Literal

import duckdb
import numpy as np
import pyarrow as pa

from backend.analytics.db import CELL_SIZES_M, AnalyticsDB
from backend.analytics.dwell import active_sessions
from backend.analytics.filters import AnalyticsFilters
from backend.analytics.ingest import HOUR_US, MAX_EARLIER_HOURS
from backend.analytics.schemas import HeatmapGrid, StoreGeometry

Metric = Literal["occupancy", "visits"]
Normalize = Literal["seconds", "per_session", "percent"]
Cell = tuple[int, int, float]


def _precomputed_size(cell_m: float) -> float | None:
    for s in CELL_SIZES_M:
        if math.isclose(cell_m, s, rel_tol=1e-9):
            return s
    return None


def _multiple_of_precomputed(cell_m: float) -> tuple[float, int] | None:
    """(size, n) with cell_m == n * size exactly for the largest precomputed size, else None.

    The sizes are powers of two, so floor(x / cell_m) == floor(floor(x / size) / n) for every
    float32 x (the rounding of x / cell_m cannot cross an integer): the coarse cells are the
    union of n * n precomputed ones, exactly as if computed from the points.
    """
    for s in sorted(CELL_SIZES_M, reverse=True):
        n = round(cell_m / s)
        if n >= 2 and n * s == cell_m:
            return s, n
    return None


def _unique_value(metric: Metric, whole_sessions: bool) -> str:
    if whole_sessions:
        # Every hour of every session is in: count each session's first hour in the cell.
        if metric == "occupancy":
            return "count(*) FILTER (WHERE seen_before = 0)"
        return "count(*) FILTER (WHERE entries > 0 AND entered_before = 0)"
    return (
        "count(DISTINCT session_id)"
        if metric == "occupancy"
        else "count(DISTINCT CASE WHEN entries > 0 THEN session_id END)"
    )


def _sum_value(metric: Metric) -> str:
    return "sum(seconds)" if metric == "occupancy" else "sum(entries)"


def _rows(cur: duckdb.DuckDBPyConnection, sql: str, params: list[object]) -> list[Cell]:
    return [(int(a), int(b), float(c)) for a, b, c in cur.execute(sql, params).fetchall()]


def _earlier_passing_hours(hours: np.ndarray) -> np.ndarray:
    """For each passing hour h (epoch hours, distinct): bit d set if h - d passes too."""
    back = np.zeros(len(hours), dtype=np.int64)
    for d in range(1, MAX_EARLIER_HOURS + 1):
        back |= np.isin(hours - d, hours).astype(np.int64) << d
    return back


def _unique_in_hours(
    cur: duckdb.DuckDBPyConnection, filters: AnalyticsFilters, size: float, metric: Metric
) -> list[Cell] | None:
    """Sessions per cell inside a time filter without count(DISTINCT), or None if unsupported.

    A (session, hour, cell) row counts when its hour passes and none of the session's earlier
    hours in the cell (`seen_before`, one bit per hour back) passes: the session's first passing
    hour in the cell. Sessions spanning more than `MAX_EARLIER_HOURS` hours are not covered.
    """
    span = cur.execute(
        "SELECT coalesce(max(epoch_us(end_ts) // ? - epoch_us(start_ts) // ?), 0)"
        " FROM ingested_sessions WHERE store_id = ?",
        [HOUR_US, HOUR_US, filters.store_id],
    ).fetchone()
    if span is None or span[0] > MAX_EARLIER_HOURS:
        return None
    where, params = filters.where("hour_ts")
    got = cur.execute(
        f"SELECT DISTINCT epoch_us(hour_ts) // ? FROM session_hours {where}", [HOUR_US, *params]
    ).fetchall()
    hours = np.array(sorted(h for (h,) in got), dtype=np.int64)
    if not len(hours):
        return []
    cur.register(
        "_passing_hours",
        pa.table(
            {
                "hour_ts": pa.array(hours * HOUR_US, pa.timestamp("us")),
                "back": _earlier_passing_hours(hours),
            }
        ),
    )
    try:
        base, base_params = filters.where(alias="c", time=False)
        before = "seen_before" if metric == "occupancy" else "entered_before"
        cond = "" if metric == "occupancy" else "AND c.entries > 0"
        return _rows(
            cur,
            f"""
            SELECT c.ix, c.iy, count(*) FROM cells c JOIN _passing_hours h USING (hour_ts)
            {base} AND c.cell_m = ? {cond} AND (c.{before} & h.back) = 0
            GROUP BY c.ix, c.iy
            """,
            [*base_params, size],
        )
    finally:
        cur.unregister("_passing_hours")


def heatmap_cells(
    db: AnalyticsDB,
    filters: AnalyticsFilters,
    *,
    cell_m: float,
    metric: Metric = "occupancy",
    unique_sessions: bool = False,
) -> list[Cell]:
    """(ix, iy, value) for every cell with data, before normalization.

    Precomputed sizes read `cells`; occupancy on a multiple of one sums (or counts distinct
    sessions over) its cells; anything else is computed from the points.
    """
    where, params = filters.where("hour_ts")
    size = _precomputed_size(cell_m)
    coarse = _multiple_of_precomputed(cell_m) if size is None else None
    with db.cursor() as cur:
        if size is not None:
            if unique_sessions and filters.has_time_filter:
                got = _unique_in_hours(cur, filters, size, metric)
                if got is not None:
                    return got
            value = (
                _unique_value(metric, not filters.has_time_filter)
                if unique_sessions
                else _sum_value(metric)
            )
            sql = f"SELECT ix, iy, {value} FROM cells {where} AND cell_m = ? GROUP BY ix, iy"
            return _rows(cur, sql, [*params, size])
        if coarse is not None and metric == "occupancy":
            base, n = coarse
            value = "count(DISTINCT session_id)" if unique_sessions else "sum(seconds)"
            sql = f"""
            SELECT CAST(floor(ix / ?) AS INTEGER) AS cx, CAST(floor(iy / ?) AS INTEGER) AS cy,
                {value}
            FROM cells {where} AND cell_m = ? GROUP BY cx, cy
            """
            return _rows(cur, sql, [float(n), float(n), *params, base])
        cells = """
            SELECT session_id, store_id, source, hour_ts, dur_s,
                CAST(floor(CAST(x AS DOUBLE) / ?) AS INTEGER) AS ix,
                CAST(floor(CAST(y AS DOUBLE) / ?) AS INTEGER) AS iy,
                t, frame_index
            FROM points"""
        if metric == "occupancy":
            value = "count(DISTINCT session_id)" if unique_sessions else "sum(dur_s)"
            sql = f"SELECT ix, iy, {value} FROM ({cells} {where}) GROUP BY ix, iy"
            return _rows(cur, sql, [float(cell_m), float(cell_m), *params])
        # Entries need each point's predecessor in the whole session, so filter after the window.
        value = (
            "count(DISTINCT CASE WHEN entries > 0 THEN session_id END)"
            if unique_sessions
            else "sum(entries)"
        )
        sql = f"""
        WITH p AS ({cells} WHERE store_id = ?),
        e AS (
            SELECT *,
                CAST(coalesce(lag(ix) OVER w <> ix OR lag(iy) OVER w <> iy, true) AS INTEGER)
                    AS entries
            FROM p WINDOW w AS (PARTITION BY session_id ORDER BY t, frame_index)
        )
        SELECT ix, iy, {value} FROM e {where} GROUP BY ix, iy
        """
        return _rows(cur, sql, [float(cell_m), float(cell_m), filters.store_id, *params])


def heatmap(
    db: AnalyticsDB,
    filters: AnalyticsFilters,
    geometry: StoreGeometry,
    *,
    cell_m: float = 1.0,
    metric: Metric = "occupancy",
    unique_sessions: bool = False,
    normalize: Normalize = "seconds",
    percentile: float = 99.0,
) -> HeatmapGrid:
    """The grid over the store's extent with its robust colour cap."""
    if not 0.05 <= cell_m <= 50:
        raise ValueError("cell_m must be between 0.05 and 50 m")
    cells = heatmap_cells(
        db, filters, cell_m=cell_m, metric=metric, unique_sessions=unique_sessions
    )
    nx = max(1, math.ceil(geometry.width_m / cell_m - 1e-9))
    ny = max(1, math.ceil(geometry.height_m / cell_m - 1e-9))
    grid = np.zeros((ny, nx))
    if cells:
        arr = np.array(cells)
        ix, iy = arr[:, 0].astype(int), arr[:, 1].astype(int)
        inside = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
        grid[iy[inside], ix[inside]] = arr[inside, 2]
    sessions = active_sessions(db, filters)
    if normalize == "per_session":
        grid = grid / sessions if sessions else grid * 0.0
    elif normalize == "percent":
        total = grid.sum()
        grid = grid / total * 100.0 if total > 0 else grid
    nonzero = grid[grid > 0]
    cap = float(np.percentile(nonzero, percentile)) if nonzero.size else 0.0
    return HeatmapGrid(
        filters=filters,
        metric=metric,
        normalize=normalize,
        unique_sessions=unique_sessions,
        cell_m=cell_m,
        nx=nx,
        ny=ny,
        extent=(0.0, nx * cell_m, 0.0, ny * cell_m),
        values=grid.tolist(),
        sessions=sessions,
        color_max=cap,
        percentile=percentile,
        max_value=float(grid.max()) if grid.size else 0.0,
        total=float(grid.sum()),
    )
