"""Heatmaps over the store frame: time-weighted occupancy or cell entries, on a metre grid.

Cell sizes in `CELL_SIZES_M` read the per-session cell counts made at ingest (fast); any other
size is computed from the points (exact, slower). With `unique_sessions` a session counts at
most once per cell, so a parked cart does not saturate the map.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from backend.analytics.db import CELL_SIZES_M, AnalyticsDB
from backend.analytics.dwell import active_sessions
from backend.analytics.filters import AnalyticsFilters
from backend.analytics.schemas import HeatmapGrid, StoreGeometry

Metric = Literal["occupancy", "visits"]
Normalize = Literal["seconds", "per_session", "percent"]


def _precomputed_size(cell_m: float) -> float | None:
    for s in CELL_SIZES_M:
        if math.isclose(cell_m, s, rel_tol=1e-9):
            return s
    return None


def _value_expr(metric: Metric, unique_sessions: bool, whole_sessions: bool = False) -> str:
    if unique_sessions and whole_sessions:
        # Every hour of every session is in: count each session's first hour in the cell.
        flag = "first_seen" if metric == "occupancy" else "first_entry"
        return f"sum(CAST({flag} AS INTEGER))"
    if unique_sessions:
        return (
            "count(DISTINCT session_id)"
            if metric == "occupancy"
            else "count(DISTINCT CASE WHEN entries > 0 THEN session_id END)"
        )
    return "sum(seconds)" if metric == "occupancy" else "sum(entries)"


def heatmap_cells(
    db: AnalyticsDB,
    filters: AnalyticsFilters,
    *,
    cell_m: float,
    metric: Metric = "occupancy",
    unique_sessions: bool = False,
) -> list[tuple[int, int, float]]:
    """(ix, iy, value) for every cell with data, before normalization."""
    where, params = filters.where("hour_ts")
    size = _precomputed_size(cell_m)
    whole = not filters.has_time_filter and size is not None
    value = _value_expr(metric, unique_sessions, whole_sessions=whole)
    if size is not None:
        sql = f"SELECT ix, iy, {value} FROM cells {where} AND cell_m = ? GROUP BY ix, iy"
        params = [*params, size]
    else:
        # Entries need each point's predecessor in the whole session, so filter after the window.
        sql = f"""
        WITH p AS (
            SELECT session_id, store_id, source, hour_ts, dur_s,
                CAST(floor(CAST(x AS DOUBLE) / ?) AS INTEGER) AS ix,
                CAST(floor(CAST(y AS DOUBLE) / ?) AS INTEGER) AS iy,
                t, frame_index
            FROM points WHERE store_id = ?
        ),
        e AS (
            SELECT *, dur_s AS seconds,
                CAST(coalesce(lag(ix) OVER w <> ix OR lag(iy) OVER w <> iy, true) AS INTEGER)
                    AS entries
            FROM p WINDOW w AS (PARTITION BY session_id ORDER BY t, frame_index)
        )
        SELECT ix, iy, {value} FROM e {where} GROUP BY ix, iy
        """
        params = [float(cell_m), float(cell_m), filters.store_id, *params]
    with db.cursor() as cur:
        return [(int(a), int(b), float(c)) for a, b, c in cur.execute(sql, params).fetchall()]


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
