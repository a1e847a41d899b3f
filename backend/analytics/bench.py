"""`egocart bench analytics`: ingest rate and per-endpoint latency against pandas, same run.

Generates random sessions (`synthetic.py`), writes one Parquet file per session as the worker
does, ingests them (`AnalyticsDB.ingest_many`), then times every analytics view warm in DuckDB
and the pandas reference (`reference.py`) on the same points held in memory, checking both give
the same answer.
"""

from __future__ import annotations

import math
import os
import tempfile
import time
from collections.abc import Callable, Iterator
from datetime import timedelta
from pathlib import Path
from typing import Any

import click
import numpy as np
import pyarrow as pa
from rich.console import Console
from rich.progress import Progress
from rich.table import Table

from backend.analytics import reference as ref
from backend.analytics.compare import compare
from backend.analytics.db import AnalyticsDB
from backend.analytics.dwell import dwell
from backend.analytics.filters import AnalyticsFilters
from backend.analytics.heatmap import heatmap
from backend.analytics.occupancy import occupancy
from backend.analytics.schemas import StoreGeometry
from backend.analytics.stops import stops
from backend.analytics.synthetic import GridStore, synthetic_points, write_sessions
from backend.analytics.transitions import transitions

GOAL_P95_MS = 200.0
GOAL_SPEEDUP = 10.0
GOAL_INGEST_PPS = 1_000_000


def _times(fn: Callable[[], Any], n: int) -> list[float]:
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t0) * 1000.0)
    return out


def _pct(ms: list[float], q: float) -> float:
    return float(np.percentile(ms, q))


@click.command("analytics")
@click.option("--points", default=1_000_000, show_default=True, help="Points to generate.")
@click.option("--session-s", default=3600.0, show_default=True, help="Seconds per session.")
@click.option("--fps", default=3.0, show_default=True, help="Sampling rate of the sessions.")
@click.option("--noise-m", default=0.3, show_default=True, help="Position noise (zone flicker).")
@click.option("--repeats", default=30, show_default=True, help="Warm DuckDB runs per endpoint.")
@click.option("--pandas-repeats", default=3, show_default=True, help="pandas runs per endpoint.")
@click.option("--batch", default=100, show_default=True, help="Sessions per ingest transaction.")
@click.option("--workdir", type=click.Path(path_type=Path), default=None, help="Temp files here.")
@click.option("--markdown", "show_markdown", is_flag=True, help="Also print the table as Markdown.")
def bench_analytics(
    points: int,
    session_s: float,
    fps: float,
    noise_m: float,
    repeats: int,
    pandas_repeats: int,
    batch: int,
    workdir: Path | None,
    show_markdown: bool,
) -> None:
    """Ingest N points, then p50/p95 per endpoint in DuckDB and the speed-up over pandas."""
    console = Console(width=110)
    console.print(f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} at start")
    with tempfile.TemporaryDirectory(dir=workdir) as tmp:
        _run(
            console,
            Path(tmp),
            points,
            session_s,
            fps,
            noise_m,
            repeats,
            pandas_repeats,
            batch,
            show_markdown,
        )


def _run(
    console: Console,
    tmp: Path,
    points: int,
    session_s: float,
    fps: float,
    noise_m: float,
    repeats: int,
    pandas_repeats: int,
    batch: int,
    show_markdown: bool,
) -> None:
    """Generate, ingest, check DuckDB against pandas, time every endpoint, print the table."""
    store = GridStore()
    geo = StoreGeometry.from_spec(store.spec())
    tables, items = _generate(console, tmp, store, points, session_s, fps, noise_m)
    n_points, n_sessions = sum(t.num_rows for t in tables), len(items)
    console.print(f"{n_points:,} points in {n_sessions} sessions of {session_s:g} s at {fps:g} fps")
    db = AnalyticsDB(tmp / "analytics.duckdb")
    _ingest(console, db, items, batch, n_points)
    with console.status("pandas: loading and preparing the points"):
        import pyarrow as pa

        t0 = time.perf_counter()
        df = ref.prepare(pa.concat_tables(tables).to_pandas())
        prep_s = time.perf_counter() - t0
    del tables
    console.print(f"pandas prepare (durations, binned speed; once, not counted): {prep_s:.1f} s")
    f_all = AnalyticsFilters(store_id=store.slug)
    agree = _agree(db, df, geo, f_all)
    rows = _time_cases(console, _cases(db, df, geo, f_all), repeats, pandas_repeats)
    _report(console, rows, n_points, n_sessions, show_markdown)
    console.print(
        f"DuckDB and pandas agree on dwell and transitions: {'yes' if agree else 'NO'};"
        f" goals: p95 <= {GOAL_P95_MS:g} ms warm, >= {GOAL_SPEEDUP:g}x pandas"
    )
    console.print(f"load average {os.getloadavg()[0]:.1f} at the end")
    db.close()
    if not agree:
        raise click.ClickException("DuckDB and pandas disagree")


def _generate(
    console: Console,
    tmp: Path,
    store: GridStore,
    points: int,
    session_s: float,
    fps: float,
    noise_m: float,
) -> tuple[list[pa.Table], list[tuple[Path, str]]]:
    """Random sessions in chunks of 50, one Parquet file per session as the worker writes them."""
    n_sessions = max(1, math.ceil(points / (session_s * fps)))
    chunk = 50
    items: list[tuple[Path, str]] = []
    tables = []
    with Progress(console=console, transient=True) as progress:
        task = progress.add_task(f"generating {n_sessions} sessions", total=n_sessions)
        for i, start in enumerate(range(0, n_sessions, chunk)):
            n = min(chunk, n_sessions - start)
            table = synthetic_points(
                n,
                duration_s=session_s,
                fps=fps,
                seed=i,
                store=store,
                sources=("localized", "simulated"),
                noise_m=noise_m,
                jitter=0.2,
                gap_prob=0.001,
                prefix=f"c{i:04d}-",
            )
            tables.append(table)
            items += write_sessions(table, tmp / "parquet")
            progress.advance(task, n)
    return tables, items


def _ingest(
    console: Console, db: AnalyticsDB, items: list[tuple[Path, str]], batch: int, n_points: int
) -> None:
    """The bulk path (`ingest_many`: the next batch is read and derived while one is written),
    then one-session replaces."""
    with Progress(console=console, transient=True) as progress:
        task = progress.add_task("ingesting", total=len(items))
        t0, c0 = time.perf_counter(), time.process_time()

        def batches() -> Iterator[list[tuple[Path, str]]]:
            for k in range(0, len(items), batch):
                yield items[k : k + batch]
                progress.advance(task, len(items[k : k + batch]))

        db.ingest_many(batches())
        ingest_s, ingest_cpu = time.perf_counter() - t0, time.process_time() - c0
    one = _times(lambda: db.ingest_session(*items[0]), 3)
    pps = n_points / ingest_s
    console.print(
        f"ingest: {ingest_s:.1f} s wall, {pps:,.0f} points/s (goal {GOAL_INGEST_PPS:,}:"
        f" {'met' if pps >= GOAL_INGEST_PPS else 'missed'}); {ingest_cpu:.1f} CPU-s over all"
        f" threads; one-session replace p50 {_pct(one, 50):.0f} ms"
    )


Case = tuple[str, Callable[[], Any], Callable[[], Any]]


def _cases(db: AnalyticsDB, df: Any, geo: StoreGeometry, f_all: AnalyticsFilters) -> list[Case]:
    """Every endpoint timed: (name, DuckDB call, pandas reference call)."""
    f_cut = AnalyticsFilters(
        store_id=f_all.store_id,
        hours=list(range(10, 18)),
        weekdays=[1, 2, 3, 4, 5],
        sources=["localized"],
    )
    days = sorted(df["hour_ts"].dt.date.unique())
    mid = days[len(days) // 2]
    a = (days[0], mid - timedelta(days=1))
    b = (mid, days[-1])

    def ref_compare() -> None:
        for d0, d1 in (a, b):
            fx = f_all.with_dates(d0, d1)
            ref.dwell(df, fx)
            ref.transitions(df, fx)

    return [
        ("dwell", lambda: dwell(db, f_all, geo), lambda: ref.dwell(df, f_all)),
        ("dwell, filtered", lambda: dwell(db, f_cut, geo), lambda: ref.dwell(df, f_cut)),
        ("transitions", lambda: transitions(db, f_all, geo), lambda: ref.transitions(df, f_all)),
        (
            "heatmap occupancy 1 m",
            lambda: heatmap(db, f_all, geo, cell_m=1.0),
            lambda: ref.heatmap(df, f_all, cell_m=1.0),
        ),
        (
            "heatmap visits 0.5 m, unique",
            lambda: heatmap(db, f_all, geo, cell_m=0.5, metric="visits", unique_sessions=True),
            lambda: ref.heatmap(df, f_all, cell_m=0.5, metric="visits", unique_sessions=True),
        ),
        (
            "heatmap occupancy 0.5 m, unique, filtered",
            lambda: heatmap(db, f_cut, geo, cell_m=0.5, unique_sessions=True),
            lambda: ref.heatmap(df, f_cut, cell_m=0.5, unique_sessions=True),
        ),
        (
            "heatmap occupancy 1.5 m (from 0.5 m cells)",
            lambda: heatmap(db, f_all, geo, cell_m=1.5),
            lambda: ref.heatmap(df, f_all, cell_m=1.5),
        ),
        (
            "heatmap occupancy 0.75 m (from points)",
            lambda: heatmap(db, f_all, geo, cell_m=0.75),
            lambda: ref.heatmap(df, f_all, cell_m=0.75),
        ),
        ("occupancy", lambda: occupancy(db, f_all, geo), lambda: ref.occupancy(df, f_all)),
        ("stops", lambda: stops(db, f_all, geo), lambda: ref.stops(df, f_all)),
        ("compare", lambda: compare(db, f_all, geo, a=a, b=b), ref_compare),
    ]


def _agree(db: AnalyticsDB, df: Any, geo: StoreGeometry, f_all: AnalyticsFilters) -> bool:
    """Same answers from DuckDB and pandas on dwell and transitions, before timing anything."""
    got = dwell(db, f_all, geo)
    want = ref.dwell(df, f_all)
    want_total = want["total_s"].to_dict()
    want_visits = want["visits"].to_dict()
    agree = all(
        math.isclose(z.total_s, want_total[z.zone_id], rel_tol=1e-9)
        and z.visits == want_visits[z.zone_id]
        for z in got.zones
        if z.visits
    )
    moves = {(t.from_zone, t.to_zone): t.count for t in transitions(db, f_all, geo).transitions}
    return agree and moves == ref.transitions(df, f_all)[0]


Row = tuple[str, list[float], list[float]]


def _time_cases(
    console: Console, cases: list[Case], repeats: int, pandas_repeats: int
) -> list[Row]:
    """Milliseconds per run of each case: DuckDB warm, then pandas."""
    with Progress(console=console, transient=True) as progress:
        task = progress.add_task("timing endpoints", total=len(cases))
        rows = []
        for name, duck, pandas_fn in cases:
            duck()  # warm: first run loads column segments into memory
            d_ms = _times(duck, repeats)
            p_ms = _times(pandas_fn, pandas_repeats)
            rows.append((name, d_ms, p_ms))
            progress.advance(task)
    return rows


def _report(
    console: Console, rows: list[Row], n_points: int, n_sessions: int, show_markdown: bool
) -> None:
    """The latency table (and its Markdown) with the goals met or missed."""
    table = Table(title=f"Analytics latency, {n_points:,} points, {n_sessions} sessions")
    for col in ("endpoint", "DuckDB p50 ms", "DuckDB p95 ms", "pandas p50 ms", "speed-up", "goals"):
        table.add_column(col, justify="left" if col == "endpoint" else "right")
    markdown = [
        "| endpoint | DuckDB p50 ms | DuckDB p95 ms | pandas p50 ms | speed-up | goals |",
        "|---|---:|---:|---:|---:|---|",
    ]
    for name, d_ms, p_ms in rows:
        speedup = _pct(p_ms, 50) / _pct(d_ms, 50)
        ok = _pct(d_ms, 95) <= GOAL_P95_MS and speedup >= GOAL_SPEEDUP
        cells = (
            name,
            f"{_pct(d_ms, 50):.1f}",
            f"{_pct(d_ms, 95):.1f}",
            f"{_pct(p_ms, 50):.0f}",
            f"{speedup:.0f}x",
            "met" if ok else "missed",
        )
        table.add_row(*cells)
        markdown.append("| " + " | ".join(cells) + " |")
    console.print(table)
    if show_markdown:
        console.print("\n".join(markdown), markup=False, highlight=False, soft_wrap=True)
