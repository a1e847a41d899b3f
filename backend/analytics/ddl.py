"""The tables of analytics.duckdb: their DDL, the ingest SQL, and whether a file is outdated."""

from __future__ import annotations

import duckdb

from backend.analytics.visits import STAYS_DDL
from backend.domain.trajectory import COLUMNS

POINTS_DDL = """
CREATE TABLE IF NOT EXISTS points (
    session_id VARCHAR NOT NULL,
    store_id VARCHAR NOT NULL,
    frame_index INTEGER NOT NULL,
    t DOUBLE NOT NULL,
    ts TIMESTAMPTZ NOT NULL,
    x REAL NOT NULL,
    y REAL NOT NULL,
    u REAL NOT NULL,
    v REAL NOT NULL,
    heading_deg REAL NOT NULL,
    zone_id SMALLINT NOT NULL,
    zone_confidence REAL,
    position_sigma_m REAL,
    source VARCHAR NOT NULL,
    dur_s DOUBLE NOT NULL,
    speed_mps DOUBLE,
    hour_ts TIMESTAMP NOT NULL
)
"""

SESSIONS_DDL = """
CREATE TABLE IF NOT EXISTS ingested_sessions (
    session_id VARCHAR PRIMARY KEY,
    store_id VARCHAR NOT NULL,
    source VARCHAR NOT NULL,
    start_ts TIMESTAMPTZ NOT NULL,
    end_ts TIMESTAMPTZ NOT NULL,
    duration_s DOUBLE NOT NULL,
    n_points INTEGER NOT NULL,
    ingested_at TIMESTAMPTZ NOT NULL DEFAULT now()
)
"""

DERIVED_DDL = (
    STAYS_DDL,
    """
    CREATE TABLE IF NOT EXISTS zone_runs (
        session_id VARCHAR NOT NULL,
        store_id VARCHAR NOT NULL,
        source VARCHAR NOT NULL,
        run_index INTEGER NOT NULL,
        zone_id SMALLINT NOT NULL,
        start_t DOUBLE NOT NULL,
        end_t DOUBLE NOT NULL,
        start_ts TIMESTAMP NOT NULL,
        duration_s DOUBLE NOT NULL,
        n_points INTEGER NOT NULL
    )
    """,
    """
    CREATE TABLE IF NOT EXISTS still_runs (
        session_id VARCHAR NOT NULL,
        store_id VARCHAR NOT NULL,
        source VARCHAR NOT NULL,
        run_index INTEGER NOT NULL,
        zone_id SMALLINT NOT NULL,
        start_t DOUBLE NOT NULL,
        start_ts TIMESTAMP NOT NULL,
        duration_s DOUBLE NOT NULL,
        x DOUBLE NOT NULL,
        y DOUBLE NOT NULL
    )
    """,
    """
    CREATE TABLE IF NOT EXISTS cells (
        session_id VARCHAR NOT NULL,
        store_id VARCHAR NOT NULL,
        source VARCHAR NOT NULL,
        hour_ts TIMESTAMP NOT NULL,
        cell_m REAL NOT NULL,
        ix INTEGER NOT NULL,
        iy INTEGER NOT NULL,
        seconds DOUBLE NOT NULL,
        n_points INTEGER NOT NULL,
        entries INTEGER NOT NULL,
        seen_before BIGINT NOT NULL,
        entered_before BIGINT NOT NULL
    )
    """,
    """
    CREATE TABLE IF NOT EXISTS session_hours (
        session_id VARCHAR NOT NULL,
        store_id VARCHAR NOT NULL,
        source VARCHAR NOT NULL,
        hour_ts TIMESTAMP NOT NULL,
        zone_id SMALLINT NOT NULL,
        seconds DOUBLE NOT NULL,
        still_s DOUBLE NOT NULL,
        n_points INTEGER NOT NULL
    )
    """,
)


READ_SQL = f"""
SELECT {", ".join(COLUMNS)} FROM read_parquet($files)
WHERE session_id IN (SELECT unnest($sessions))
"""

POINTS_INSERT_SQL = """
INSERT INTO points SELECT session_id, store_id, frame_index, t, ts, x, y, u, v, heading_deg,
    zone_id, zone_confidence, position_sigma_m, source, dur_s, speed_mps, hour_ts
FROM _stage
"""

# Derived tables come from `ingest.derive_tables` (numpy segment reductions over the sorted
# points) and are inserted as Arrow tables, in this order.
DERIVED_TABLES = ("ingested_sessions", "zone_runs", "stays", "still_runs", "cells", "session_hours")

# Every table keyed by session; a replace deletes from all of them in the same transaction.
SESSION_TABLES: tuple[str, ...] = (
    "points",
    "ingested_sessions",
    "zone_runs",
    "stays",
    "still_runs",
    "cells",
    "session_hours",
)
ALL_DDL = (POINTS_DDL, SESSIONS_DDL, *DERIVED_DDL)


def _columns(con: duckdb.DuckDBPyConnection) -> dict[str, list[tuple[str, str]]]:
    rows = con.execute(
        "SELECT table_name, column_name, data_type FROM information_schema.columns"
        " WHERE table_schema = 'main' ORDER BY table_name, ordinal_position"
    ).fetchall()
    out: dict[str, list[tuple[str, str]]] = {}
    for table, col, kind in rows:
        out.setdefault(table, []).append((col, kind))
    return out


def outdated_tables(con: duckdb.DuckDBPyConnection) -> set[str]:
    """The session tables of this file, if any of them differs from this version's schema."""
    have = {t: c for t, c in _columns(con).items() if t in SESSION_TABLES}
    if "points" not in have:
        return set()
    scratch = duckdb.connect()
    for ddl in ALL_DDL:
        scratch.execute(ddl)
    want = _columns(scratch)
    scratch.close()
    if all(have.get(t) == want[t] for t in want):
        return set()
    return set(have)
