"""Builders for analytics tests: hand-written and random trajectories in a real DuckDB file."""

from __future__ import annotations

from collections.abc import Sequence
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from backend.analytics.db import AnalyticsDB
from backend.analytics.schemas import StoreGeometry
from backend.analytics.synthetic import GridStore, write_sessions
from backend.domain.trajectory import POINT_SCHEMA, write_parquet_atomic

STORE = GridStore()
MONDAY = datetime(2026, 3, 2, 9, 0, tzinfo=UTC)


def session_table(
    session_id: str,
    legs: Sequence[tuple[float, float, float]],
    *,
    fps: float = 3.0,
    start: datetime = MONDAY,
    source: str = "localized",
    store: GridStore = STORE,
) -> pa.Table:
    """Points of one cart that stands at (x, y) for each leg's seconds, in order.

    The cart jumps between legs, so a leg of d seconds lasts exactly d seconds in the data.
    """
    n_per = [round(d * fps) for _x, _y, d in legs]
    x = np.concatenate([np.full(n, lx) for (lx, _y, _d), n in zip(legs, n_per, strict=True)])
    y = np.concatenate([np.full(n, ly) for (_x, ly, _d), n in zip(legs, n_per, strict=True)])
    n = len(x)
    t = np.arange(n) / fps
    ts = [start + timedelta(seconds=float(s)) for s in t]
    return pa.table(
        {
            "session_id": [session_id] * n,
            "store_id": [store.slug] * n,
            "frame_index": np.arange(n, dtype=np.int32),
            "t": t,
            "ts": pa.array(ts, pa.timestamp("us", tz="UTC")),
            "x": x.astype(np.float32),
            "y": y.astype(np.float32),
            "u": np.ones(n, np.float32),
            "v": np.zeros(n, np.float32),
            "heading_deg": np.zeros(n, np.float32),
            "zone_id": store.zone_of(x, y),
            "zone_confidence": np.ones(n, np.float32),
            "position_sigma_m": np.zeros(n, np.float32),
            "source": [source] * n,
        }
    ).cast(POINT_SCHEMA)


def zone_centre(zone_id: int, store: GridStore = STORE) -> tuple[float, float]:
    zw, zh = store.width_m / store.nx, store.height_m / store.ny
    return ((zone_id % store.nx + 0.5) * zw, (zone_id // store.nx + 0.5) * zh)


def ingest_tables(db: AnalyticsDB, tables: Sequence[pa.Table], directory: Path) -> None:
    """Write each session as the worker would (atomic Parquet) and ingest it."""
    for table in tables:
        sid = table.column("session_id")[0].as_py()
        path = write_parquet_atomic(table, directory / f"{sid}.parquet")
        db.ingest_session(path, sid)


def ingest_random(db: AnalyticsDB, table: pa.Table, directory: Path) -> None:
    db.ingest_sessions(write_sessions(table, directory))


@pytest.fixture
def geometry() -> StoreGeometry:
    return StoreGeometry.from_spec(STORE.spec())


@pytest.fixture
def db(tmp_path: Path):
    adb = AnalyticsDB(tmp_path / "analytics.duckdb")
    yield adb
    adb.close()
