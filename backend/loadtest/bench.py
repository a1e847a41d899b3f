"""`egocart bench load`: dashboard users and uploads against a running API, on loopback only.

Without --url it copies the current data dir's databases into a temp folder and starts its own
API there, so the benchmark never writes into real data. Every request loop is bounded by
--duration and stops by itself.
"""

from __future__ import annotations

import asyncio
import os
import random
import shutil
import socket
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from datetime import date, timedelta
from pathlib import Path
from urllib.parse import urlparse

import click
import httpx

from backend.core.settings import get_settings

ANALYTICS_GOAL_P95_MS = 500.0
MEMORY_FLAT_PCT = 5.0


@dataclass
class Stats:
    latencies: dict[str, list[float]] = field(default_factory=dict)
    errors: dict[str, list[str]] = field(default_factory=dict)

    def add(self, name: str, ms: float, error: str | None) -> None:
        self.latencies.setdefault(name, []).append(ms)
        if error:
            self.errors.setdefault(name, []).append(error)


def _p(values: list[float], q: float) -> float:
    if not values:
        return 0.0
    s = sorted(values)
    return s[min(len(s) - 1, round(q * (len(s) - 1)))]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _check_loopback(url: str) -> None:
    host = urlparse(url).hostname or ""
    if not (host in ("localhost", "::1") or host.startswith("127.")):
        raise click.ClickException("the load benchmark only targets loopback addresses")


async def _login(
    client: httpx.AsyncClient, username: str | None, password: str | None
) -> dict[str, str]:
    if not username:
        return {}
    r = await client.post("/api/auth/login", json={"username": username, "password": password})
    if r.status_code == 404:
        return {}
    r.raise_for_status()
    return {"X-CSRF-Token": r.json().get("csrf_token", "")}


Params = dict[str, str | int | float]


def _dashboard_requests(store: str, days: list[date]) -> list[tuple[str, str, Params]]:
    d0 = random.choice(days)
    d1 = d0 + timedelta(days=random.randint(0, 6))
    base: Params = {
        "store_id": store,
        "date_from": d0.isoformat(),
        "date_to": d1.isoformat(),
    }
    if random.random() < 0.3:
        base["sources"] = random.choice(["simulated", "localized"])
    return [
        ("dwell", "/api/analytics/dwell", base),
        ("heatmap", "/api/analytics/heatmap", {**base, "cell_m": random.choice([0.5, 1.0])}),
        ("heatmap figure", "/api/analytics/heatmap", {**base, "format": "figure"}),
        ("transitions", "/api/analytics/transitions", base),
        ("occupancy", "/api/analytics/occupancy", base),
        ("stops", "/api/analytics/stops", base),
        ("sessions", "/api/sessions", {"store_id": store, "limit": 50}),
    ]


Auth = tuple[httpx.Cookies, dict[str, str]]


async def _signed_in(url: str, creds: tuple[str | None, str | None]) -> Auth:
    """One sign-in per role, shared by its simulated users (people sign in once, then browse)."""
    async with httpx.AsyncClient(base_url=url, timeout=120) as client:
        headers = await _login(client, *creds)
        return client.cookies, headers


async def _dashboard_user(
    url: str,
    auth: Auth,
    store: str,
    days: list[date],
    until: float,
    stats: Stats,
    user: tuple[int, int],
) -> None:
    """One manager going round the dashboard's panels; user i of n starts i/n of the way round
    (people do not all open the same panel first, and a short run still reaches every one)."""
    async with httpx.AsyncClient(base_url=url, timeout=30, cookies=auth[0]) as client:
        while time.monotonic() < until:
            panels = _dashboard_requests(store, days)
            k = user[0] * len(panels) // max(1, user[1])
            for name, path, params in panels[k:] + panels[:k]:
                if time.monotonic() >= until:
                    return
                t0 = time.perf_counter()
                try:
                    r = await client.get(path, params=params)
                    err = None if r.status_code < 400 else f"{r.status_code} {r.text[:120]}"
                except httpx.HTTPError as exc:
                    err = f"{type(exc).__name__}: {exc}"
                stats.add(name, (time.perf_counter() - t0) * 1000, err)
                await asyncio.sleep(random.uniform(0.2, 1.0))  # a person reading the panel


async def _uploader(
    url: str, auth: Auth, store: str, video: bytes, until: float, stats: Stats
) -> None:
    async with httpx.AsyncClient(base_url=url, timeout=120, cookies=auth[0]) as client:
        headers = auth[1]
        while time.monotonic() < until:
            body = video + os.urandom(64)  # new bytes each time: a new video, not a dedupe hit
            t0 = time.perf_counter()
            try:
                r = await client.post(
                    "/api/videos",
                    files={"file": ("load.mp4", body, "video/mp4")},
                    data={"store_id": store},
                    headers=headers,
                )
                err = None if r.status_code in (200, 201) else f"{r.status_code} {r.text[:120]}"
            except httpx.HTTPError as exc:
                err = f"{type(exc).__name__}: {exc}"
            stats.add("upload", (time.perf_counter() - t0) * 1000, err)
            await asyncio.sleep(random.uniform(2.0, 5.0))


async def _memory(pid: int | None, until: float, samples: list[float]) -> None:
    if pid is None:
        return
    import psutil

    proc = psutil.Process(pid)
    while time.monotonic() < until:
        samples.append(proc.memory_info().rss / 2**20)
        await asyncio.sleep(5.0)


async def _run(
    url: str,
    users: int,
    uploads: int,
    duration: float,
    store: str,
    days: list[date],
    video: bytes,
    viewer: tuple[str | None, str | None],
    uploader: tuple[str | None, str | None],
    pid: int | None,
) -> tuple[Stats, list[float]]:
    stats, mem = Stats(), list[float]()
    viewing = await _signed_in(url, viewer)
    uploading = await _signed_in(url, uploader)
    until = time.monotonic() + duration
    tasks = [
        _dashboard_user(url, viewing, store, days, until, stats, (i, users)) for i in range(users)
    ]
    tasks += [_uploader(url, uploading, store, video, until, stats) for _ in range(uploads)]
    await asyncio.gather(*tasks, _memory(pid, until, mem))
    return stats, mem


def _start_server(data_dir: Path) -> tuple[subprocess.Popen[bytes], str, Path]:
    settings = get_settings()
    tmp = Path(tempfile.mkdtemp(prefix="egocart-load-"))
    if (settings.data_dir / "egocart.db").is_file():
        # The backup API copies committed rows still in the WAL file, unlike a file copy.
        src = sqlite3.connect(settings.data_dir / "egocart.db")
        dst = sqlite3.connect(tmp / "egocart.db")
        with dst:
            src.backup(dst)
        src.close()
        dst.close()
    if settings.duckdb_path.is_file():
        shutil.copy2(settings.duckdb_path, tmp / "analytics.duckdb")
        # Sessions ingested since the last checkpoint are only in the WAL: DuckDB replays it.
        wal = settings.duckdb_path.with_name(settings.duckdb_path.name + ".wal")
        if wal.is_file():
            shutil.copy2(wal, tmp / "analytics.duckdb.wal")
    if settings.stores_dir.is_dir():
        shutil.copytree(settings.stores_dir, tmp / "stores")
    proc, url = serve_on_loopback(tmp, EGOCART_KEEP_RAW_VIDEOS_DAYS="30")
    return proc, url, tmp


def serve_on_loopback(
    data_dir: Path, *args: str, **env_extra: str
) -> tuple[subprocess.Popen[bytes], str]:
    """`egocart serve` on a free loopback port over ``data_dir`` (SQLite there), once it answers
    /api/health; ``args`` go to `serve` (e.g. ``--no-migrate``)."""
    port = _free_port()
    env = dict(os.environ, EGOCART_DATA_DIR=str(data_dir), DATABASE_URL="", **env_extra)
    proc = subprocess.Popen(
        [sys.executable, "-m", "backend.cli", "serve", "--port", str(port), *args],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            if httpx.get(url + "/api/health", timeout=2).status_code == 200:
                return proc, url
        except httpx.HTTPError:
            time.sleep(0.3)
    proc.kill()
    raise click.ClickException("the API did not start")


def _sample_video(settings_data: Path) -> bytes:
    for p in sorted((settings_data / "demo-store" / "sessions").glob("*/video.mp4")):
        return p.read_bytes()
    raise click.ClickException(
        "no demo session video found: run `make demo` first (or pass --video)"
    )


@click.command("load")
@click.option(
    "--url",
    default=None,
    help="A running API on loopback; default: start one on a copy of the data.",
)
@click.option("--users", default=50, show_default=True)
@click.option("--uploads", default=5, show_default=True)
@click.option("--duration", default=300.0, show_default=True, help="Seconds.")
@click.option("--store", default="demo", show_default=True)
@click.option(
    "--viewer",
    default="manager:demo-manager-pass",
    show_default=True,
    help="user:password of the dashboard users",
)
@click.option(
    "--uploader",
    default="uploader:demo-uploader-pass",
    show_default=True,
    help="user:password of the uploaders",
)
@click.option("--video", type=click.Path(exists=True, path_type=Path), default=None)
def bench_load(
    url: str | None,
    users: int,
    uploads: int,
    duration: float,
    store: str,
    viewer: str,
    uploader: str,
    video: Path | None,
) -> None:
    """Concurrent dashboard users and uploads: errors, p95 latency per endpoint, server memory."""
    from rich.console import Console
    from rich.table import Table

    settings = get_settings()
    video_bytes = video.read_bytes() if video else _sample_video(settings.data_dir)
    proc = tmp = None
    if url is None:
        proc, url, tmp = _start_server(settings.data_dir)
    _check_loopback(url)
    today = date.today()
    days = [today - timedelta(days=k) for k in range(1, 15)]
    split = lambda s: tuple(s.split(":", 1)) if s else (None, None)  # noqa: E731
    try:
        stats, mem = asyncio.run(
            _run(
                url,
                users,
                uploads,
                duration,
                store,
                days,
                video_bytes,
                split(viewer),
                split(uploader),
                proc.pid if proc else None,
            )
        )  # type: ignore[arg-type]
    finally:
        if proc is not None:
            proc.terminate()
            proc.wait(timeout=30)
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)

    console = Console()
    table = Table(
        title=f"{users} dashboard users + {uploads} uploaders for {duration:.0f} s at {url}"
    )
    for col in ("endpoint", "requests", "errors", "p50 ms", "p95 ms", "max ms"):
        table.add_column(col, justify="right" if col != "endpoint" else "left")
    worst_p95, total_errors = 0.0, 0
    for name, lat in stats.latencies.items():
        errs = len(stats.errors.get(name, []))
        total_errors += errs
        p95 = _p(lat, 0.95)
        if name not in ("upload", "sessions"):
            worst_p95 = max(worst_p95, p95)
        table.add_row(
            name, str(len(lat)), str(errs), f"{_p(lat, 0.5):.0f}", f"{p95:.0f}", f"{max(lat):.0f}"
        )
    console.print(table)
    for name, messages in stats.errors.items():
        console.print(f"[red]{name}[/]: {messages[0]}  (x{len(messages)})")
    flat = True
    if mem:
        k = max(1, len(mem) // 5)
        fifths = [statistics.mean(mem[i * k : (i + 1) * k] or mem[-k:]) for i in range(5)]
        first, last = fifths[0], fifths[-1]
        # Flat: after the first fifth (DuckDB's buffers and the pooled connections warm up), the
        # last fifth's mean RSS is within MEMORY_FLAT_PCT of the second fifth's.
        after_warmup = 100 * (last - fifths[1]) / fifths[1]
        flat = after_warmup <= MEMORY_FLAT_PCT
        console.print(
            "API memory (RSS, MiB) by fifth of the run: "
            + ", ".join(f"{m:.0f}" for m in fifths)
            + f"; max {max(mem):.0f}; growth {100 * (last - first) / first:+.1f}% overall, "
            f"{after_warmup:+.1f}% after the first fifth (warm-up)"
        )
    ok = total_errors == 0 and worst_p95 <= ANALYTICS_GOAL_P95_MS and flat
    console.print(
        f"errors: {total_errors}; worst analytics p95: {worst_p95:.0f} ms "
        f"(goal <= {ANALYTICS_GOAL_P95_MS:.0f} ms); memory "
        f"{'flat' if flat else 'growing'} (goal: within {MEMORY_FLAT_PCT:g}% after warm-up): "
        f"{'PASS' if ok else 'FAIL'}"
    )
