"""The DuckDB owner: only the API process opens analytics.duckdb (ARCHITECTURE decision 2).

The definitions every metric shares are in `definitions.py`.
"""

from __future__ import annotations

import threading
from collections.abc import Iterable, Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import duckdb
import pyarrow as pa

from backend.analytics.definitions import (
    CELL_SIZES_M,
    MAX_POINT_GAP_S,
    SPEED_BIN_S,
    STOP_SPEED_MPS,
)
from backend.analytics.ingest import derive_points, derive_tables
from backend.analytics.visits import STAYS_DDL
from backend.core.memory import release_free_memory
from backend.domain.trajectory import COLUMNS

__all__ = [
    "CELL_SIZES_M",
    "MAX_POINT_GAP_S",
    "SPEED_BIN_S",
    "STOP_SPEED_MPS",
    "AnalyticsDB",
    "PreparedBatch",
]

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


@dataclass(frozen=True)
class PreparedBatch:
    """The rows of a batch of sessions, read and derived, ready for `AnalyticsDB.write`."""

    sessions: list[str]
    stage: pa.Table  # the points with their per-point columns (`derive_points`)
    derived: dict[str, pa.Table]  # every derived table (`derive_tables`)
    n_points: int


class AnalyticsDB:
    """One read-write DuckDB connection; readers use per-call cursors (MVCC snapshots)."""

    # DuckDB 2.0 keeps native memory after queries with joins (about 1.7 kB each, measured: a
    # loop of joins on one connection grows the process's malloc heap by 10-30 MiB over tens of
    # thousands of queries, and closing the connection frees it all). Long-running readers would
    # grow for hours, so the connection is reopened after `recycle_after` cursors (0: never). A reopen
    # waits for cursors in flight (at most RECYCLE_WAIT_S, else it retries later).
    RECYCLE_WAIT_S = 2.0

    def __init__(self, path: Path | str, *, recycle_after: int = 5000) -> None:
        self.recycle_after = recycle_after
        self.path = Path(path) if str(path) != ":memory:" else path
        if isinstance(self.path, Path):
            self.path.parent.mkdir(parents=True, exist_ok=True)
        self._con = duckdb.connect(str(path))
        self._write_lock = threading.Lock()
        self._gate = threading.Condition()
        self._active = 0  # cursors open now
        self._served = 0  # cursors opened since the connection was (re)opened
        self._recycling = False
        self._held = threading.local()  # cursors this thread holds (nested ones never wait)
        self.recycles = 0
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
            self._insert(cur, self._derive(raw, batch, origin=table))
        cur.execute(f"DROP TABLE {table}")

    def close(self) -> None:
        with self._gate:
            self.recycle_after = 0
            self._gate.wait_for(lambda: not self._recycling, 10 * self.RECYCLE_WAIT_S)
            self._con.close()

    @contextmanager
    def cursor(self) -> Iterator[duckdb.DuckDBPyConnection]:
        """A cursor for one thread; it sees only committed sessions."""
        held = getattr(self._held, "n", 0)
        with self._gate:
            while self._recycling and held == 0:
                self._gate.wait()
            cur = self._con.cursor()
            self._active += 1
            self._served += 1
        self._held.n = held + 1
        try:
            yield cur
        finally:
            cur.close()
            self._held.n = held
            with self._gate:
                self._active -= 1
                due = (
                    self.recycle_after > 0
                    and self._served >= self.recycle_after
                    and not self._recycling
                    and isinstance(self.path, Path)
                )
                if due:
                    self._recycling = True
                self._gate.notify_all()
            if due:
                threading.Thread(target=self._recycle, name="duckdb-recycle", daemon=True).start()

    def _recycle(self) -> None:
        """Close and reopen the connection once no cursor is open; new cursors wait meanwhile."""
        try:
            with self._gate:
                if not self._gate.wait_for(lambda: self._active == 0, self.RECYCLE_WAIT_S):
                    self._served = self.recycle_after // 2  # busy: try again a little later
                    return
                self._con.close()
                self._con = duckdb.connect(str(self.path))
                self._con.execute("SET TimeZone = 'UTC'")
                self._served = 0
                self.recycles += 1
        finally:
            with self._gate:
                self._recycling = False
                self._gate.notify_all()
        release_free_memory()

    def ingest_session(self, parquet_path: Path | str, session_id: str) -> int:
        """Replace one session's points (and derived rows) with the Parquet file's, atomically."""
        return self.ingest_sessions([(parquet_path, session_id)])

    def ingest_sessions(self, items: Sequence[tuple[Path | str, str]]) -> int:
        """Replace several sessions in one transaction (bulk loads); returns the points ingested."""
        if not items:
            return 0
        return self.write(self.prepare(items))

    def ingest_many(self, batches: Iterable[Sequence[tuple[Path | str, str]]]) -> int:
        """`ingest_sessions` for each batch, one transaction each, pipelined: one background
        thread reads and derives the next batch while this one is written (both release the
        GIL). Batches before a failing one stay committed; returns the points ingested."""
        total = 0
        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="ingest-prepare") as pool:
            it = iter(b for b in batches if b)
            first = next(it, None)
            if first is None:
                return 0
            pending: Future[PreparedBatch] = pool.submit(self.prepare, first)
            try:
                while True:
                    batch = pending.result()
                    nxt = next(it, None)
                    if nxt is not None:
                        pending = pool.submit(self.prepare, nxt)
                    total += self.write(batch)
                    if nxt is None:
                        return total
            finally:
                pending.cancel()

    def prepare(self, items: Sequence[tuple[Path | str, str]]) -> PreparedBatch:
        """Read the sessions' Parquet files and derive every row to insert; takes no lock and
        touches no table, so it may run beside a write."""
        files = sorted({str(p) for p, _ in items})
        sessions = sorted({s for _, s in items})
        # A cursor of its own, in file order (the ingest cursor's unordered setting would
        # make `derive_points` sort).
        with self.cursor() as cur:
            raw = cur.sql(READ_SQL, params={"files": files, "sessions": sessions})
            return self._derive(raw.to_arrow_table(), sessions, origin=files[0])

    def write(self, batch: PreparedBatch) -> int:
        """Replace the batch's sessions with its rows in one transaction; returns its points."""
        with self._write_lock, self.cursor() as cur:
            # Only this cursor: rows need no order (every view sorts or groups), and without it
            # DuckDB writes the inserted row groups in parallel and skips most of the checkpoint
            # work (measured: 0.5 of 2.0 CPU-s per million points).
            cur.execute("SET SESSION preserve_insertion_order = false")
            cur.execute("BEGIN TRANSACTION")
            try:
                self._delete(cur, batch.sessions)
                self._insert(cur, batch)
                cur.execute("COMMIT")
            except BaseException:
                cur.execute("ROLLBACK")
                raise
        return batch.n_points

    def _derive(self, raw: pa.Table, sessions: list[str], origin: str) -> PreparedBatch:
        if raw.num_rows == 0:
            raise ValueError(f"{origin} holds no points for session {sessions[0]}")
        stage = derive_points(raw)
        derived = derive_tables(stage)
        got = derived["ingested_sessions"]
        counts = dict(
            zip(
                got.column("session_id").to_pylist(),
                got.column("n_points").to_pylist(),
                strict=True,
            )
        )
        missing = [s for s in sessions if s not in counts]
        if missing:
            raise ValueError(f"{origin} holds no points for session {missing[0]}")
        return PreparedBatch(sessions, stage, derived, int(sum(counts.values())))

    def _insert(self, cur: duckdb.DuckDBPyConnection, batch: PreparedBatch) -> None:
        """Insert the points and every derived row (inside the caller's transaction)."""
        cur.register("_stage", batch.stage)
        try:
            cur.execute(POINTS_INSERT_SQL)
            for name in DERIVED_TABLES:
                table = batch.derived[name]
                cur.register("_derived", table)
                try:
                    cols = ", ".join(table.column_names)
                    cur.execute(f"INSERT INTO {name} ({cols}) SELECT {cols} FROM _derived")
                finally:
                    cur.unregister("_derived")
            for hook in self.ingest_hooks:
                for sid in batch.sessions:
                    hook(cur, sid)
        finally:
            cur.unregister("_stage")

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
