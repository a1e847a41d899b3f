"""The trajectory point schema shared by worker (Parquet writer) and API (DuckDB ingest)."""

from __future__ import annotations

import os
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

SOURCES = ("localized", "simulated", "ground_truth")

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
