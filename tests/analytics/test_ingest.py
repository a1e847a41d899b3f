"""Ingest replaces a session atomically, derived tables included, even under concurrent reads."""

from __future__ import annotations

import threading
from pathlib import Path

import pytest

from backend.analytics.db import CELL_SIZES_M, AnalyticsDB
from backend.analytics.dwell import dwell
from backend.analytics.filters import AnalyticsFilters
from backend.analytics.schemas import StoreGeometry
from backend.domain.trajectory import write_parquet_atomic
from tests.analytics.conftest import STORE, session_table, zone_centre

F = AnalyticsFilters(store_id=STORE.slug)

CONSISTENCY_SQL = """
SELECT s.session_id, s.n_points,
    (SELECT count(*) FROM points p WHERE p.session_id = s.session_id),
    (SELECT sum(n_points) FROM zone_runs r WHERE r.session_id = s.session_id),
    (SELECT sum(n_points) FROM session_hours h WHERE h.session_id = s.session_id),
    (SELECT sum(n_points) FROM cells c WHERE c.session_id = s.session_id AND c.cell_m = 1.0),
    (SELECT sum(duration_s) FROM zone_runs r WHERE r.session_id = s.session_id)
FROM ingested_sessions s ORDER BY s.session_id
"""


def test_reingesting_a_session_replaces_it_everywhere(
    db: AnalyticsDB, tmp_path: Path, geometry: StoreGeometry
) -> None:
    first = write_parquet_atomic(
        session_table("s1", [(*zone_centre(0), 60.0)]), tmp_path / "v1.parquet"
    )
    second = write_parquet_atomic(
        session_table("s1", [(*zone_centre(4), 30.0), (*zone_centre(5), 30.0)]),
        tmp_path / "v2.parquet",
    )
    assert db.ingest_session(first, "s1") == 180
    assert db.ingest_session(first, "s1") == 180  # idempotent: at-least-once delivery is safe
    before = {z.zone_id for z in dwell(db, F, geometry).zones if z.visits}
    assert db.ingest_session(second, "s1") == 180
    after = {z.zone_id for z in dwell(db, F, geometry).zones if z.visits}
    assert (before, after) == ({0}, {4, 5})
    with db.cursor() as cur:
        rows = cur.execute(CONSISTENCY_SQL).fetchall()
        assert [r[:6] for r in rows] == [("s1", 180, 180, 180, 180, 180)]
        n_cells = cur.execute("SELECT count(DISTINCT cell_m) FROM cells").fetchone()
    assert n_cells == (len(CELL_SIZES_M),)

    db.delete_session("s1")
    with db.cursor() as cur:
        for table in db.session_tables:
            assert cur.execute(f"SELECT count(*) FROM {table}").fetchone() == (0,), table


def test_a_failed_ingest_leaves_the_previous_version(
    db: AnalyticsDB, tmp_path: Path, geometry: StoreGeometry
) -> None:
    good = write_parquet_atomic(
        session_table("s1", [(*zone_centre(0), 60.0)]), tmp_path / "good.parquet"
    )
    other = write_parquet_atomic(
        session_table("s2", [(*zone_centre(1), 60.0)]), tmp_path / "other.parquet"
    )
    db.ingest_session(good, "s1")
    with pytest.raises(ValueError, match="no points for session s1"):
        db.ingest_session(other, "s1")
    with pytest.raises(Exception):  # noqa: B017 - any DuckDB IO error will do
        db.ingest_session(tmp_path / "missing.parquet", "s1")
    rows = {z.zone_id: z.total_s for z in dwell(db, F, geometry).zones if z.visits}
    assert rows == {0: pytest.approx(60.0 - 1 / 3)}


def test_readers_never_see_a_half_replaced_session(db: AnalyticsDB, tmp_path: Path) -> None:
    versions = {}
    for sid in ("a", "b", "c"):
        versions[sid] = [
            write_parquet_atomic(
                session_table(sid, [(*zone_centre(0), 40.0)]), tmp_path / f"{sid}-short.parquet"
            ),
            write_parquet_atomic(
                session_table(sid, [(*zone_centre(1), 50.0), (*zone_centre(2), 70.0)], fps=10),
                tmp_path / f"{sid}-long.parquet",
            ),
        ]
        db.ingest_session(versions[sid][0], sid)
    valid = {(120, 40.0 - 1 / 3), (1200, 120.0 - 0.1)}
    stop = threading.Event()
    problems: list[str] = []
    reads = [0]

    def writer() -> None:
        try:
            for i in range(8):
                for sid, (short, long) in versions.items():
                    db.ingest_session(long if i % 2 == 0 else short, sid)
        finally:
            stop.set()

    def reader() -> None:
        while not stop.is_set():
            with db.cursor() as cur:
                rows = cur.execute(CONSISTENCY_SQL).fetchall()
            reads[0] += 1
            if [r[0] for r in rows] != ["a", "b", "c"]:
                problems.append(f"sessions seen: {[r[0] for r in rows]}")
            for sid, n, n_pts, n_runs, n_hours, n_cells, dur in rows:
                if len({n, n_pts, n_runs, n_hours, n_cells}) != 1:
                    problems.append(f"{sid}: {n} {n_pts} {n_runs} {n_hours} {n_cells}")
                if not any(n == vn and abs(dur - vd) < 1e-6 for vn, vd in valid):
                    problems.append(f"{sid}: {n} points, {dur} s is neither version")

    threads = [threading.Thread(target=writer)] + [
        threading.Thread(target=reader) for _ in range(3)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert reads[0] > 10
    assert problems == []


def test_a_file_from_the_first_schema_is_upgraded_on_open(
    tmp_path: Path, geometry: StoreGeometry
) -> None:
    """analytics.duckdb written before the derived tables existed keeps its sessions."""
    import duckdb

    path = tmp_path / "old.duckdb"
    parquet = write_parquet_atomic(
        session_table("old", [(*zone_centre(2), 30.0), (*zone_centre(3), 30.0)]),
        tmp_path / "old.parquet",
    )
    con = duckdb.connect(str(path))
    con.execute(
        "CREATE TABLE points (session_id VARCHAR NOT NULL, store_id VARCHAR NOT NULL,"
        " frame_index INTEGER NOT NULL, t DOUBLE NOT NULL, ts TIMESTAMPTZ NOT NULL,"
        " x REAL NOT NULL, y REAL NOT NULL, u REAL NOT NULL, v REAL NOT NULL,"
        " heading_deg REAL NOT NULL, zone_id SMALLINT NOT NULL, zone_confidence REAL,"
        " position_sigma_m REAL, source VARCHAR NOT NULL)"
    )
    con.execute(f"INSERT INTO points SELECT * FROM read_parquet('{parquet}')")
    con.execute(
        "CREATE TABLE ingested_sessions (session_id VARCHAR PRIMARY KEY, store_id VARCHAR NOT"
        " NULL, source VARCHAR NOT NULL, start_ts TIMESTAMPTZ NOT NULL, end_ts TIMESTAMPTZ NOT"
        " NULL, duration_s DOUBLE NOT NULL, n_points INTEGER NOT NULL, ingested_at TIMESTAMPTZ"
        " NOT NULL DEFAULT now())"
    )
    con.execute(
        "INSERT INTO ingested_sessions (session_id, store_id, source, start_ts, end_ts,"
        " duration_s, n_points) SELECT 'old', any_value(store_id), 'localized', min(ts),"
        " max(ts), max(t), count(*) FROM points"
    )
    con.close()
    db = AnalyticsDB(path)
    try:
        visited = {z.zone_id: z.total_s for z in dwell(db, F, geometry).zones if z.visits}
        assert visited == {2: pytest.approx(30.0), 3: pytest.approx(30.0 - 1 / 3)}
        with db.cursor() as cur:
            assert cur.execute(CONSISTENCY_SQL).fetchall()[0][:6] == (
                "old",
                180,
                180,
                180,
                180,
                180,
            )
    finally:
        db.close()


def test_a_file_whose_derived_tables_changed_is_rebuilt_from_its_points(
    tmp_path: Path, geometry: StoreGeometry
) -> None:
    path = tmp_path / "analytics.duckdb"
    db = AnalyticsDB(path)
    parquet = write_parquet_atomic(
        session_table("s1", [(*zone_centre(4), 30.0), (*zone_centre(5), 30.0)]),
        tmp_path / "s1.parquet",
    )
    db.ingest_session(parquet, "s1")
    with db.cursor() as cur:  # as if an older version had stored cells without these flags
        cur.execute("ALTER TABLE cells DROP COLUMN entered_before")
        cur.execute("DELETE FROM stays")
    db.close()
    db = AnalyticsDB(path)
    try:
        visited = {z.zone_id: z.visits for z in dwell(db, F, geometry).zones if z.visits}
        assert visited == {4: 1, 5: 1}
        with db.cursor() as cur:
            assert cur.execute(CONSISTENCY_SQL).fetchall()[0][:6] == ("s1", 180, 180, 180, 180, 180)
            cols = {r[0] for r in cur.execute("DESCRIBE cells").fetchall()}
        assert "entered_before" in cols
    finally:
        db.close()


def test_ingest_many_pipelines_batches_and_keeps_those_before_a_failure(
    db: AnalyticsDB, tmp_path: Path
) -> None:
    files = {
        sid: write_parquet_atomic(
            session_table(sid, [(*zone_centre(k % 4), 20.0)]), tmp_path / f"{sid}.parquet"
        )
        for k, sid in enumerate(("a", "b", "c", "d", "e"))
    }
    batches = [[(files["a"], "a"), (files["b"], "b")], [], [(files["c"], "c")], [(files["d"], "d")]]
    assert db.ingest_many(iter(batches)) == 4 * 60
    assert db.ingest_many([]) == 0
    bad = [[(files["e"], "e")], [(files["a"], "a"), (files["e"], "a")], [(files["b"], "x")]]
    with pytest.raises(ValueError, match="no points for session x"):
        db.ingest_many(bad)
    with db.cursor() as cur:
        rows = cur.execute(CONSISTENCY_SQL).fetchall()
    assert [r[0] for r in rows] == ["a", "b", "c", "d", "e"]
    assert all(len(set(r[1:6])) == 1 for r in rows)


def test_the_connection_is_reopened_under_load_and_answers_stay_the_same(
    db: AnalyticsDB, tmp_path: Path, geometry: StoreGeometry
) -> None:
    """A long-running API reopens its DuckDB connection now and then (DuckDB keeps memory after
    joins): readers and a writer running meanwhile get the same answers and no errors."""
    db.recycle_after = 40
    first = write_parquet_atomic(
        session_table("s1", [(*zone_centre(0), 60.0), (*zone_centre(3), 30.0)]),
        tmp_path / "s1.parquet",
    )
    db.ingest_session(first, "s1")
    expected = {z.zone_id: z.total_s for z in dwell(db, F, geometry).zones if z.visits}
    problems: list[str] = []

    def reader() -> None:
        for _ in range(60):
            try:
                got = {z.zone_id: z.total_s for z in dwell(db, F, geometry).zones if z.visits}
                with db.cursor() as outer, db.cursor() as inner:  # nested cursors never wait
                    n = outer.execute("SELECT count(*) FROM points").fetchone()
                    assert inner.execute("SELECT count(*) FROM points").fetchone() == n
            except Exception as exc:
                problems.append(repr(exc))
                return
            if got != expected:
                problems.append(f"dwell {got} != {expected}")

    def writer() -> None:
        for _ in range(10):
            try:
                db.ingest_session(first, "s1")  # the same version again: answers unchanged
            except Exception as exc:
                problems.append(repr(exc))

    threads = [threading.Thread(target=reader) for _ in range(4)]
    threads.append(threading.Thread(target=writer))
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert problems == []
    assert db.recycles >= 2
    with db.cursor() as cur:
        assert cur.execute("SELECT count(*) FROM ingested_sessions").fetchone() == (1,)
