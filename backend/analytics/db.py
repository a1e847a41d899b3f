"""The DuckDB owner: only the API process opens analytics.duckdb (ARCHITECTURE decision 2)."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import duckdb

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
    source VARCHAR NOT NULL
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


class AnalyticsDB:
    """One read-write DuckDB connection; readers use per-call cursors (MVCC snapshots)."""

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path) if str(path) != ":memory:" else path
        if isinstance(self.path, Path):
            self.path.parent.mkdir(parents=True, exist_ok=True)
        self._con = duckdb.connect(str(path))
        self._write_lock = threading.Lock()
        with self._write_lock:
            self._con.execute(POINTS_DDL)
            self._con.execute(SESSIONS_DDL)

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
        """Replace one session's points with the Parquet file's, in one transaction."""
        with self._write_lock, self.cursor() as cur:
            cur.execute("BEGIN TRANSACTION")
            try:
                self._delete(cur, session_id)
                cur.execute(
                    "INSERT INTO points SELECT session_id, store_id, frame_index, t, ts, x, y, u, v,"
                    " heading_deg, zone_id, zone_confidence, position_sigma_m, source"
                    " FROM read_parquet(?) WHERE session_id = ? ORDER BY frame_index",
                    [str(parquet_path), session_id],
                )
                row = cur.execute(
                    "SELECT count(*), min(ts), max(ts), max(t), any_value(store_id), any_value(source)"
                    " FROM points WHERE session_id = ?",
                    [session_id],
                ).fetchone()
                assert row is not None
                n = int(row[0])
                if n == 0:
                    raise ValueError(f"{parquet_path} holds no points for session {session_id}")
                cur.execute(
                    "INSERT INTO ingested_sessions (session_id, store_id, source, start_ts, end_ts,"
                    " duration_s, n_points) VALUES (?, ?, ?, ?, ?, ?, ?)",
                    [session_id, row[4], row[5], row[1], row[2], float(row[3] or 0.0), n],
                )
                for hook in self.ingest_hooks:
                    hook(cur, session_id)
                cur.execute("COMMIT")
            except BaseException:
                cur.execute("ROLLBACK")
                raise
        return n

    def delete_session(self, session_id: str) -> None:
        """Remove a session from every analytics table."""
        with self._write_lock, self.cursor() as cur:
            cur.execute("BEGIN TRANSACTION")
            try:
                self._delete(cur, session_id)
                cur.execute("COMMIT")
            except BaseException:
                cur.execute("ROLLBACK")
                raise

    def _delete(self, cur: duckdb.DuckDBPyConnection, session_id: str) -> None:
        for table in self.session_tables:
            cur.execute(f"DELETE FROM {table} WHERE session_id = ?", [session_id])

    # Derived tables (analytics) register here: a hook fills them inside the ingest transaction.
    session_tables: tuple[str, ...] = ("points", "ingested_sessions")
    ingest_hooks: tuple = ()
