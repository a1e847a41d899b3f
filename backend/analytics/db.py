"""The DuckDB owner: only the API process opens analytics.duckdb (ARCHITECTURE decision 2).

The definitions every metric shares are in `definitions.py`.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import duckdb
import pyarrow as pa

from backend.analytics.definitions import (
    CELL_SIZES_M,
    MAX_POINT_GAP_S,
    SPEED_BIN_S,
    STOP_SPEED_MPS,
)
from backend.analytics.ingest import derive_points
from backend.analytics.visits import INGEST_SQL as STAYS_INGEST_SQL
from backend.analytics.visits import STAYS_DDL
from backend.trajectories.schema import COLUMNS

__all__ = ["CELL_SIZES_M", "MAX_POINT_GAP_S", "SPEED_BIN_S", "STOP_SPEED_MPS", "AnalyticsDB"]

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
        first_seen BOOLEAN NOT NULL,
        first_entry BOOLEAN NOT NULL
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

DERIVE_SQL = (
    """
    INSERT INTO points SELECT session_id, store_id, frame_index, t, ts, x, y, u, v, heading_deg,
        zone_id, zone_confidence, position_sigma_m, source, dur_s, speed_mps, hour_ts
    FROM _stage
    """,
    """
    INSERT INTO ingested_sessions (session_id, store_id, source, start_ts, end_ts, duration_s,
        n_points)
    SELECT session_id, any_value(store_id), any_value(source), min(ts), max(ts),
        max(t) - min(t), count(*)
    FROM _stage GROUP BY session_id
    """,
    """
    INSERT INTO zone_runs
    SELECT session_id, any_value(store_id), any_value(source), zone_run, any_value(zone_id),
        min(t), max(t) + arg_max(dur_s, t), timezone('UTC', min(ts)), sum(dur_s), count(*)
    FROM _stage GROUP BY session_id, zone_run
    """,
    STAYS_INGEST_SQL,
    """
    INSERT INTO still_runs
    SELECT session_id, any_value(store_id), any_value(source), still_run, arg_min(zone_id, t),
        min(t), timezone('UTC', min(ts)), sum(dur_s), avg(CAST(x AS DOUBLE)), avg(CAST(y AS DOUBLE))
    FROM _stage WHERE still GROUP BY session_id, still_run
    """,
    *(
        # first_seen / first_entry mark the session's first hour in (or into) the cell, so
        # "one per session" maps without time filters are a plain sum (see heatmap.py).
        f"""
        INSERT INTO cells
        SELECT *, row_number() OVER w = 1,
            coalesce(hour_ts = min(CASE WHEN entries > 0 THEN hour_ts END) OVER w, false)
        FROM (
            SELECT session_id, any_value(store_id) AS store_id, any_value(source) AS source,
                hour_ts, {s!r} AS cell_m, ix{k} AS ix, iy{k} AS iy, sum(dur_s) AS seconds,
                count(*) AS n_points, sum(enter{k}) AS entries
            FROM _stage GROUP BY session_id, hour_ts, ix{k}, iy{k}
        )
        WINDOW w AS (PARTITION BY session_id, ix, iy ORDER BY hour_ts
            ROWS BETWEEN UNBOUNDED PRECEDING AND UNBOUNDED FOLLOWING)
        """
        for k, s in enumerate(CELL_SIZES_M)
    ),
    """
    INSERT INTO session_hours
    SELECT session_id, any_value(store_id), any_value(source), hour_ts, zone_id, sum(dur_s),
        sum(CASE WHEN still THEN dur_s ELSE 0.0 END), count(*)
    FROM _stage GROUP BY session_id, hour_ts, zone_id
    """,
)


class AnalyticsDB:
    """One read-write DuckDB connection; readers use per-call cursors (MVCC snapshots)."""

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path) if str(path) != ":memory:" else path
        if isinstance(self.path, Path):
            self.path.parent.mkdir(parents=True, exist_ok=True)
        self._con = duckdb.connect(str(path))
        self._write_lock = threading.Lock()
        with self._write_lock:
            self._con.execute("SET TimeZone = 'UTC'")
            old = self._outdated_tables()
            self._con.execute("BEGIN TRANSACTION")
            try:
                if old:
                    # Points are the source of truth: keep them, rebuild every other table.
                    self._con.execute("ALTER TABLE points RENAME TO points_v0")
                    for table in old - {"points"}:
                        self._con.execute(f"DROP TABLE {table}")
                for ddl in (POINTS_DDL, SESSIONS_DDL, *DERIVED_DDL):
                    self._con.execute(ddl)
                if old:
                    self._rebuild_from(self._con, "points_v0")
                self._con.execute("COMMIT")
            except BaseException:
                self._con.execute("ROLLBACK")
                raise

    def _outdated_tables(self) -> set[str]:
        """The tables of this file, if any of them differs from this version's schema."""

        def columns(con: duckdb.DuckDBPyConnection) -> dict[str, list[tuple[str, str]]]:
            rows = con.execute(
                "SELECT table_name, column_name, data_type FROM information_schema.columns"
                " WHERE table_schema = 'main' ORDER BY table_name, ordinal_position"
            ).fetchall()
            out: dict[str, list[tuple[str, str]]] = {}
            for table, col, kind in rows:
                out.setdefault(table, []).append((col, kind))
            return out

        have = {t: c for t, c in columns(self._con).items() if t in self.session_tables}
        if "points" not in have:
            return set()
        scratch = duckdb.connect()
        for ddl in (POINTS_DDL, SESSIONS_DDL, *DERIVED_DDL):
            scratch.execute(ddl)
        want = columns(scratch)
        scratch.close()
        if all(have.get(t) == want[t] for t in want):
            return set()
        return set(have)

    def _rebuild_from(self, cur: duckdb.DuckDBPyConnection, table: str) -> None:
        """Derive every table again from the points of a file made by an older version."""
        cur.execute("DELETE FROM ingested_sessions")
        ids = [r[0] for r in cur.execute(f"SELECT DISTINCT session_id FROM {table}").fetchall()]
        for k in range(0, len(ids), 100):
            batch = ids[k : k + 100]
            raw = cur.sql(
                f"SELECT {', '.join(COLUMNS)} FROM {table} WHERE list_contains($s, session_id)",
                params={"s": batch},
            ).to_arrow_table()
            self._load(cur, raw, batch, origin=table)
        cur.execute(f"DROP TABLE {table}")

    def close(self) -> None:
        self._con.close()

    @contextmanager
    def cursor(self) -> Iterator[duckdb.DuckDBPyConnection]:
        """A cursor for one thread; it sees only committed sessions."""
        cur = self._con.cursor()
        try:
            yield cur
        finally:
            cur.close()

    def ingest_session(self, parquet_path: Path | str, session_id: str) -> int:
        """Replace one session's points (and derived rows) with the Parquet file's, atomically."""
        return self.ingest_sessions([(parquet_path, session_id)])

    def ingest_sessions(self, items: Sequence[tuple[Path | str, str]]) -> int:
        """Replace several sessions in one transaction (bulk loads); returns the points ingested."""
        if not items:
            return 0
        files = sorted({str(p) for p, _ in items})
        sessions = sorted({s for _, s in items})
        with self._write_lock, self.cursor() as cur:
            cur.execute("BEGIN TRANSACTION")
            try:
                self._delete(cur, sessions)
                raw = cur.sql(READ_SQL, params={"files": files, "sessions": sessions})
                n = self._load(cur, raw.to_arrow_table(), sessions, origin=files[0])
                cur.execute("COMMIT")
            except BaseException:
                cur.execute("ROLLBACK")
                raise
        return n

    def _load(
        self, cur: duckdb.DuckDBPyConnection, raw: pa.Table, sessions: list[str], origin: str
    ) -> int:
        """Insert the points of `sessions` and every derived row (inside the caller's transaction)."""
        stage = derive_points(raw)
        cur.register("_stage", stage)
        try:
            counts = dict(
                cur.execute("SELECT session_id, count(*) FROM _stage GROUP BY ALL").fetchall()
            )
            missing = [s for s in sessions if s not in counts]
            if missing:
                raise ValueError(f"{origin} holds no points for session {missing[0]}")
            for sql in DERIVE_SQL:
                cur.execute(sql)
            for hook in self.ingest_hooks:
                for sid in sessions:
                    hook(cur, sid)
        finally:
            cur.unregister("_stage")
        return int(sum(counts.values()))

    def delete_session(self, session_id: str) -> None:
        """Remove a session from every analytics table."""
        with self._write_lock, self.cursor() as cur:
            cur.execute("BEGIN TRANSACTION")
            try:
                self._delete(cur, [session_id])
                cur.execute("COMMIT")
            except BaseException:
                cur.execute("ROLLBACK")
                raise

    def _delete(self, cur: duckdb.DuckDBPyConnection, session_ids: list[str]) -> None:
        # Only sessions already there: a first ingest then scans nothing, and an equality
        # filter lets DuckDB skip row groups by their min/max session id.
        present = [
            r[0]
            for r in cur.execute(
                "SELECT session_id FROM ingested_sessions WHERE list_contains(?, session_id)",
                [session_ids],
            ).fetchall()
        ]
        for sid in present:
            for table in self.session_tables:
                cur.execute(f"DELETE FROM {table} WHERE session_id = ?", [sid])

    # Every table keyed by session; a replace deletes from all of them in the same transaction.
    session_tables: tuple[str, ...] = (
        "points",
        "ingested_sessions",
        "zone_runs",
        "stays",
        "still_runs",
        "cells",
        "session_hours",
    )
    # Extra derived tables of other modules: called as hook(cursor, session_id) inside the ingest
    # transaction, after the built-in tables are filled.
    ingest_hooks: tuple = ()
