"""One DuckDB connection shared by threads through cursors, reopened every N cursors."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import duckdb

from backend.core.memory import release_free_memory


class RecycledConnection:
    """A read-write DuckDB connection; readers use per-call cursors (MVCC snapshots).

    DuckDB 2.0 keeps native memory after queries with joins (about 1.7 kB each, measured: a
    loop of joins on one connection grows the process's malloc heap by 10-30 MiB over tens of
    thousands of queries, and closing the connection frees it all). Long-running readers would
    grow for hours, so the connection is reopened after `recycle_after` cursors (0: never). A
    reopen waits for cursors in flight (at most RECYCLE_WAIT_S, else it retries later).
    """

    RECYCLE_WAIT_S = 2.0

    def __init__(self, path: Path | str, *, recycle_after: int = 5000) -> None:
        self.recycle_after = recycle_after
        self.path = path
        self.con = duckdb.connect(str(path))
        self.con.execute("SET TimeZone = 'UTC'")
        self._gate = threading.Condition()
        self._active = 0  # cursors open now
        self._served = 0  # cursors opened since the connection was (re)opened
        self._recycling = False
        self._held = threading.local()  # cursors this thread holds (nested ones never wait)
        self.recycles = 0

    def close(self) -> None:
        with self._gate:
            self.recycle_after = 0
            self._gate.wait_for(lambda: not self._recycling, 10 * self.RECYCLE_WAIT_S)
            self.con.close()

    @contextmanager
    def cursor(self) -> Iterator[duckdb.DuckDBPyConnection]:
        """A cursor for one thread; it sees only committed sessions."""
        held = getattr(self._held, "n", 0)
        with self._gate:
            while self._recycling and held == 0:
                self._gate.wait()
            cur = self.con.cursor()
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
                self.con.close()
                self.con = duckdb.connect(str(self.path))
                self.con.execute("SET TimeZone = 'UTC'")
                self._served = 0
                self.recycles += 1
        finally:
            with self._gate:
                self._recycling = False
                self._gate.notify_all()
        release_free_memory()
