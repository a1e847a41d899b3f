"""The trajectory table: its schema, the one builder of its rows, and the atomic Parquet writer.

Every producer of trajectory points builds them with ``points_table`` (ground truth and
simulated shoppers in ``worker.sim.sessions``, the localizer in ``worker.localize.pipeline``)
and the localize job stamps the session onto them with ``assign_session``; the API ingests
the Parquet files into DuckDB with the same ``POINT_SCHEMA``. Rules that live here only:

* ``(u, v)`` is the unit heading vector and ``heading_deg = atan2(v, u)`` in (-180, 180];
* ``ts = start + t``, rounded to the microsecond; a naive ``start`` is read as UTC;
* ``zone_id`` is ``backend.domain.zones.zone_of`` of the position, ``-1`` for no zone.
"""

from __future__ import annotations

import datetime as dt
import os
from pathlib import Path
from typing import Literal, get_args

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

# Where a session's points come from; the API's filter type and (through OpenAPI) the frontend's
# `Source` are this Literal.
Source = Literal["localized", "simulated", "ground_truth"]
SOURCES: tuple[Source, ...] = get_args(Source)

POINT_SCHEMA = pa.schema(
    [
        ("session_id", pa.string()),
        ("store_id", pa.string()),
        ("frame_index", pa.int32()),
        ("t", pa.float64()),  # seconds from session start
        ("ts", pa.timestamp("us", tz="UTC")),
        ("x", pa.float32()),  # metres, store frame
        ("y", pa.float32()),
        ("u", pa.float32()),  # unit heading vector
        ("v", pa.float32()),
        ("heading_deg", pa.float32()),  # atan2(v, u) in degrees, (-180, 180]
        ("zone_id", pa.int16()),
        ("zone_confidence", pa.float32()),
        ("position_sigma_m", pa.float32()),
        ("source", pa.string()),
    ]
)

COLUMNS = [f.name for f in POINT_SCHEMA]


def write_parquet_atomic(table: pa.Table, path: Path) -> Path:
    """Write a session's points under a temp name, fsync, then rename into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    table = table.select(COLUMNS).cast(POINT_SCHEMA)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as fh:
        pq.write_table(table, fh, compression="zstd")
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)
    return path


_EPOCH = dt.datetime(1970, 1, 1, tzinfo=dt.UTC)


def _ts_us(start: dt.datetime, t: np.ndarray) -> pa.Array:
    if start.tzinfo is None:
        start = start.replace(tzinfo=dt.UTC)
    start_us = (start - _EPOCH) // dt.timedelta(microseconds=1)
    us = start_us + np.round(np.asarray(t, np.float64) * 1_000_000).astype(np.int64)
    return pa.array(us, pa.timestamp("us", tz="UTC"))


def points_table(
    *,
    store_id: str,
    t: np.ndarray,
    xy: np.ndarray,
    uv: np.ndarray,
    zone_id: np.ndarray,
    source: str,
    frame_index: np.ndarray | None = None,
    zone_confidence: np.ndarray | float = 1.0,
    position_sigma_m: np.ndarray | float = 0.0,
    session_id: str | None = None,
    start: dt.datetime | None = None,
) -> pa.Table:
    """Rows of one session in POINT_SCHEMA.

    ``xy`` and ``uv`` are ``[N, 2]``; ``uv`` is normalized here. ``frame_index`` defaults to
    0..N-1. Without ``session_id`` / ``start`` those columns are null (``assign_session``
    fills them once the session is known)."""
    t = np.asarray(t, np.float64)
    n = len(t)
    xy = np.asarray(xy, np.float64).reshape(n, 2)
    uv = np.asarray(uv, np.float64).reshape(n, 2)
    uvn = uv / np.maximum(np.linalg.norm(uv, axis=1, keepdims=True), 1e-12)
    heading = np.degrees(np.arctan2(uv[:, 1], uv[:, 0]))
    heading = np.where(heading <= -180.0, 180.0, heading)
    frames = np.arange(n) if frame_index is None else np.asarray(frame_index)
    cols = {
        "session_id": (
            pa.nulls(n, pa.string())
            if session_id is None
            else pa.array([session_id] * n, pa.string())
        ),
        "store_id": pa.array([store_id] * n, pa.string()),
        "frame_index": pa.array(frames.astype(np.int32)),
        "t": pa.array(t),
        "ts": pa.nulls(n, pa.timestamp("us", tz="UTC")) if start is None else _ts_us(start, t),
        "x": pa.array(xy[:, 0].astype(np.float32)),
        "y": pa.array(xy[:, 1].astype(np.float32)),
        "u": pa.array(uvn[:, 0].astype(np.float32)),
        "v": pa.array(uvn[:, 1].astype(np.float32)),
        "heading_deg": pa.array(heading.astype(np.float32)),
        "zone_id": pa.array(np.asarray(zone_id).astype(np.int16)),
        "zone_confidence": pa.array(np.broadcast_to(zone_confidence, n).astype(np.float32)),
        "position_sigma_m": pa.array(np.broadcast_to(position_sigma_m, n).astype(np.float32)),
        "source": pa.array([source] * n, pa.string()),
    }
    return pa.table(cols, schema=POINT_SCHEMA)


def assign_session(
    table: pa.Table, *, session_id: str, store_id: str, start: dt.datetime, source: str
) -> pa.Table:
    """The table with its session, store, source and timestamps (``ts = start + t``) set."""
    n = table.num_rows
    t = np.asarray(table.column("t").to_numpy(zero_copy_only=False), np.float64)
    cols = {name: table.column(name) for name in table.column_names}
    cols["session_id"] = pa.array([session_id] * n, pa.string())
    cols["store_id"] = pa.array([store_id] * n, pa.string())
    cols["source"] = pa.array([source] * n, pa.string())
    cols["ts"] = _ts_us(start, t)
    return pa.table({f.name: cols[f.name] for f in POINT_SCHEMA}).cast(POINT_SCHEMA)
