"""Engines and sessions for the metadata DB (SQLite by default, PostgreSQL by URL)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from functools import lru_cache
from typing import Any

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.orm import Session, sessionmaker

# Every mapped class must be known before the first flush resolves foreign keys.
import backend.db.models  # noqa: F401

# A request holds its connection until it ends (analytics requests: through the DuckDB query),
# and FastAPI runs up to 40 sync routes at once: with SQLAlchemy's default pool (5 + 10) the
# 16th concurrent request waited for a connection, and a burst of 50 dashboard users timed out
# after 30 s (measured by `egocart bench load`). SQLite connections are only file handles.
SQLITE_POOL = {"pool_size": 40, "max_overflow": 40}
POSTGRES_POOL = {"pool_size": 10, "max_overflow": 40}


def make_engine(url: str, **kwargs: Any) -> Engine:
    """An engine; SQLite gets WAL, a busy timeout and explicit BEGIN handling."""
    if url.startswith("sqlite"):
        pool = {} if ":memory:" in url or url in ("sqlite://", "sqlite:///") else SQLITE_POOL
        engine = create_engine(
            url,
            connect_args={"timeout": 30, "check_same_thread": False},
            **{**pool, **kwargs},
        )

        @event.listens_for(engine, "connect")
        def _connect(dbapi_con: Any, _rec: Any) -> None:
            # Let SQLAlchemy, not pysqlite, emit BEGIN (so we can ask for BEGIN IMMEDIATE).
            dbapi_con.isolation_level = None
            cur = dbapi_con.cursor()
            cur.execute("PRAGMA journal_mode=WAL")
            cur.execute("PRAGMA foreign_keys=ON")
            cur.execute("PRAGMA busy_timeout=30000")
            cur.execute("PRAGMA synchronous=NORMAL")
            cur.close()

        @event.listens_for(engine, "begin")
        def _begin(conn: Any) -> None:
            mode = conn.get_execution_options().get("sqlite_begin", "DEFERRED")
            conn.exec_driver_sql(f"BEGIN {mode}")

        return engine
    return create_engine(url, pool_pre_ping=True, **{**POSTGRES_POOL, **kwargs})


@lru_cache(maxsize=8)
def engine_for(url: str) -> Engine:
    """One engine per URL per process."""
    return make_engine(url)


@lru_cache(maxsize=16)
def session_factory(url: str, *, writes: bool = True) -> sessionmaker[Session]:
    """Sessions for a URL. On SQLite a unit of work that writes starts with BEGIN IMMEDIATE:
    a deferred transaction that reads and then writes fails at once ("database is locked")
    when another writer committed in between, whereas IMMEDIATE waits for the lock."""
    engine = engine_for(url)
    if writes and engine.dialect.name == "sqlite":
        engine = engine.execution_options(sqlite_begin="IMMEDIATE")
    return sessionmaker(bind=engine, expire_on_commit=False)


@contextmanager
def session_scope(url: str, *, writes: bool = True) -> Iterator[Session]:
    """A unit of work: commit on success, roll back on error."""
    db = session_factory(url, writes=writes)()
    try:
        yield db
        db.commit()
    except BaseException:
        db.rollback()
        raise
    finally:
        db.close()
