"""The DuckDB owner: only the API process opens analytics.duckdb (ARCHITECTURE decision 2).

`AnalyticsDB` ties the parts together: the tables (`ddl.py`, rebuilt from the points when a file
is from an older version), the recycled connection (`connection.py`), the ingest pipeline
(`pipeline.py`) and the derived rows (`ingest/`). The definitions every metric shares are in
`definitions.py`.
"""

from __future__ import annotations

import threading
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import duckdb
import pyarrow as pa

from backend.analytics.connection import RecycledConnection
from backend.analytics.ddl import (
    ALL_DDL,
    DERIVED_TABLES,
    POINTS_INSERT_SQL,
    READ_SQL,
    SESSION_TABLES,
    outdated_tables,
)
from backend.analytics.definitions import (
    CELL_SIZES_M,
    MAX_POINT_GAP_S,
    SPEED_BIN_S,
    STOP_SPEED_MPS,
)
from backend.analytics.ingest import derive_points, derive_tables
from backend.analytics.pipeline import run_pipelined
from backend.domain.trajectory import COLUMNS

__all__ = [
    "CELL_SIZES_M",
    "MAX_POINT_GAP_S",
    "SPEED_BIN_S",
    "STOP_SPEED_MPS",
    "AnalyticsDB",
    "PreparedBatch",
]


@dataclass(frozen=True)
class PreparedBatch:
    """The rows of a batch of sessions, read and derived, ready for `AnalyticsDB.write`."""

    sessions: list[str]
    stage: pa.Table  # the points with their per-point columns (`derive_points`)
    derived: dict[str, pa.Table]  # every derived table (`derive_tables`)
    n_points: int


class AnalyticsDB:
    """analytics.duckdb: sessions in, cursors out (see `RecycledConnection` for the cursors)."""

    RECYCLE_WAIT_S = RecycledConnection.RECYCLE_WAIT_S

    def __init__(self, path: Path | str, *, recycle_after: int = 5000) -> None:
        self.path = Path(path) if str(path) != ":memory:" else path
        if isinstance(self.path, Path):
            self.path.parent.mkdir(parents=True, exist_ok=True)
        self._conn = RecycledConnection(self.path, recycle_after=recycle_after)
        self._write_lock = threading.Lock()
        with self._write_lock:
            con = self._conn.con
            old = outdated_tables(con)
            con.execute("BEGIN TRANSACTION")
            try:
                if old:
                    # Points are the source of truth: keep them, rebuild every other table.
                    con.execute("ALTER TABLE points RENAME TO points_v0")
                    for table in old - {"points"}:
                        con.execute(f"DROP TABLE {table}")
                for ddl in ALL_DDL:
                    con.execute(ddl)
                if old:
                    self._rebuild_from(con, "points_v0")
                con.execute("COMMIT")
            except BaseException:
                con.execute("ROLLBACK")
                raise

    @property
    def recycle_after(self) -> int:
        """Cursors served before the connection is reopened (0: never)."""
        return self._conn.recycle_after

    @recycle_after.setter
    def recycle_after(self, value: int) -> None:
        self._conn.recycle_after = value

    @property
    def recycles(self) -> int:
        """How often the connection was reopened."""
        return self._conn.recycles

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
        self._conn.close()

    @contextmanager
    def cursor(self) -> Iterator[duckdb.DuckDBPyConnection]:
        """A cursor for one thread; it sees only committed sessions."""
        with self._conn.cursor() as cur:
            yield cur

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
        return run_pipelined(batches, self.prepare, self.write)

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
    session_tables: tuple[str, ...] = SESSION_TABLES
    # Extra derived tables of other modules: called as hook(cursor, session_id) inside the ingest
    # transaction, after the built-in tables are filled.
    ingest_hooks: tuple = ()
