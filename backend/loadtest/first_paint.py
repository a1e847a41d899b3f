"""`egocart bench first-paint`: how long a store manager waits for the dashboard after signing in.

Each run signs in from the login page in a fresh Chromium context (no cached bundle, as on a
first visit) and times, from the login answer: the stores list, the heatmap's answer, the heatmap
painted (first paint: the page marks its own clock at the login answer and once the frame that
shows the heat has been painted; the test driver's own sighting is printed beside it, since its
polling lags while the page is busy), and every panel ready. The baseline, run in the same process right after
each browser run, is the same API sequence without a browser (sign in, stores, the heatmap with
the exact query the page sent): the ratio says how much of the wait is the page itself (bundle,
rendering) and how much the API. The first run after the server starts is reported on its own
(cold DuckDB and Python caches); the headline is the worst and the median of the warm runs.

Without --url it starts its own API on a copy of the current data dir (like `bench load`), so the
cold run is a real cold start and nothing is written into real data. `--hog` repeats everything
beside a CPU hog on every core.
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import click
import httpx

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
GOAL_S = 1.5  # first paint after the login answer (issue 16)
DEFAULT_PATH = "/dashboard?store_id=demo"


@dataclass
class PaintRun:
    """One sign-in; seconds from the login answer unless named otherwise."""

    login_s: float  # click -> login answer (password hashing)
    stores_s: float
    heatmap_api_s: float  # the heatmap request's own duration
    first_paint_s: float  # the heatmap's first painted frame, in the page's own clock
    seen_s: float  # when the test driver saw it (its polling lags while the page is busy)
    all_panels_s: float
    api_calls: int
    calls_before_paint: list[str]
    heatmap_url: str
    # every request of the page after the login answer: (name, started s, finished s)
    timeline: list[tuple[str, float, float]]


def first_paint_once(browser: Any, base_url: str, user: str, password: str, path: str) -> PaintRun:
    """Sign in from the login page to `path` in a fresh context; time each step."""
    from urllib.parse import quote

    context = browser.new_context(base_url=base_url, viewport={"width": 1400, "height": 1000})
    try:
        page = context.new_page()
        page.goto("/login?next=" + quote(path, safe=""))
        page.get_by_label("User name").fill(user)
        page.get_by_label("Password").fill(password)
        calls: list[str] = []
        done: dict[str, float] = {}
        started: dict[str, float] = {}
        heatmap_url: list[str] = []

        every: list[tuple[str, float]] = []
        ended: dict[str, float] = {}

        def on_any(r: Any) -> None:
            every.append((r.url.split("?")[0].rsplit("/", 1)[-1] or "/", time.perf_counter()))

        def on_any_done(r: Any) -> None:
            ended.setdefault(r.url.split("?")[0].rsplit("/", 1)[-1] or "/", time.perf_counter())

        page.on("request", on_any)
        page.on("requestfinished", on_any_done)

        def on_request(r: Any) -> None:
            if "/api/" in r.url:
                name = r.url.split("?")[0].rsplit("/api/", 1)[1]
                calls.append(name)
                started.setdefault(name, time.perf_counter())
                if name == "analytics/heatmap":
                    heatmap_url.append(r.url)

        def on_finished(r: Any) -> None:
            if "/api/" in r.url:
                done.setdefault(r.url.split("?")[0].rsplit("/api/", 1)[1], time.perf_counter())

        page.on("request", on_request)
        page.on("requestfinished", on_finished)
        t0 = time.perf_counter()
        page.get_by_role("button", name="Sign in").click()
        page.get_by_test_id("heatmap-layer").wait_for(state="visible", timeout=60_000)
        t_paint = time.perf_counter()
        before_paint = list(calls)
        page.locator('[data-testid="dwell-chart"][data-ready="1"]').wait_for(timeout=60_000)
        page.get_by_test_id("compare-cards").wait_for(state="visible", timeout=60_000)
        t_all = time.perf_counter()
        signed_in = done["auth/login"]
        page.wait_for_function(
            "() => performance.getEntriesByName('egocart:heatmap-painted').length > 0",
            timeout=10_000,
        )
        in_page = page.evaluate(
            """() => performance.getEntriesByName('egocart:heatmap-painted')[0].startTime
                   - performance.getEntriesByName('egocart:signed-in')[0].startTime"""
        )
        return PaintRun(
            login_s=signed_in - t0,
            stores_s=done.get("stores", t_paint) - signed_in,
            heatmap_api_s=done["analytics/heatmap"] - started["analytics/heatmap"],
            first_paint_s=float(in_page) / 1000.0,
            seen_s=t_paint - signed_in,
            all_panels_s=t_all - signed_in,
            api_calls=len(calls),
            calls_before_paint=before_paint,
            heatmap_url=heatmap_url[0] if heatmap_url else "",
            timeline=[
                (n, round(t - signed_in, 3), round(ended.get(n, t_all) - signed_in, 3))
                for n, t in every
                if t >= signed_in - 0.5
            ],
        )
    finally:
        context.close()


def api_only_once(base_url: str, user: str, password: str, heatmap_url: str) -> float:
    """The baseline: the same sequence as the page without a browser; seconds from the login
    answer to the heatmap's answer."""
    with httpx.Client(base_url=base_url, timeout=60) as c:
        r = c.post("/api/auth/login", json={"username": user, "password": password})
        r.raise_for_status()
        t0 = time.perf_counter()
        c.get("/api/stores").raise_for_status()
        c.get(heatmap_url).raise_for_status()
        return time.perf_counter() - t0


def _summary(runs: list[PaintRun], base: list[float]) -> dict[str, Any]:
    warm, warm_base = runs[1:] or runs, base[1:] or base
    paints = [r.first_paint_s for r in warm]
    ratios = [r.first_paint_s / b for r, b in zip(warm, warm_base, strict=True) if b > 0]
    return {
        "cold_first_paint_s": runs[0].first_paint_s,
        "cold_api_s": base[0],
        "warm_first_paint_median_s": statistics.median(paints),
        "warm_first_paint_max_s": max(paints),
        "warm_all_panels_median_s": statistics.median(r.all_panels_s for r in warm),
        "warm_seen_median_s": statistics.median(r.seen_s for r in warm),
        "warm_api_median_s": statistics.median(warm_base),
        "ratio_median": statistics.median(ratios) if ratios else None,
        "ratio_max": max(ratios) if ratios else None,
        "api_calls": runs[-1].api_calls,
        "runs": [asdict(r) for r in runs],
        "api_only_s": base,
    }


def measure(base_url: str, user: str, password: str, path: str, runs: int) -> dict[str, Any]:
    """`runs` browser sign-ins, each followed by its API-only baseline."""
    from playwright.sync_api import sync_playwright
    from rich.progress import Progress

    out: list[PaintRun] = []
    base: list[float] = []
    with sync_playwright() as pw, Progress(transient=True) as bar:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        task = bar.add_task("signing in", total=runs)
        try:
            for _ in range(runs):
                run = first_paint_once(browser, base_url, user, password, path)
                out.append(run)
                base.append(api_only_once(base_url, user, password, run.heatmap_url))
                bar.advance(task)
        finally:
            browser.close()
    return _summary(out, base)


def _load() -> str:
    return (
        Path("/proc/loadavg").read_text().split(" ")[0] if os.path.exists("/proc/loadavg") else "?"
    )


@click.command("first-paint")
@click.option(
    "--url", default=None, help="A running API; default: start one on a copy of the data."
)
@click.option(
    "--runs", default=6, show_default=True, help="Sign-ins per condition (1 cold + warm)."
)
@click.option(
    "--path", "path_", default=DEFAULT_PATH, show_default=True, help="Page after sign-in."
)
@click.option("--viewer", default="manager:demo-manager-pass", show_default=True)
@click.option("--hog/--no-hog", default=True, show_default=True, help="Also beside a CPU hog.")
@click.option("--json", "json_out", type=click.Path(path_type=Path), default=None)
def bench_first_paint(
    url: str | None, runs: int, path_: str, viewer: str, hog: bool, json_out: Path | None
) -> None:
    """Dashboard first paint after sign-in in Chromium, against the same API calls without it."""
    from rich.console import Console
    from rich.table import Table

    from backend.core.settings import get_settings
    from backend.loadtest.bench import _check_loopback, _start_server
    from backend.loadtest.hog import cpu_hog

    if not Path(CHROMIUM).is_file():
        raise click.ClickException(f"no Chromium at {CHROMIUM}: apt-get install -y chromium")
    user, _, password = viewer.partition(":")
    console = Console()
    results: dict[str, Any] = {}
    conditions = ["idle", "cpu hog"] if hog else ["idle"]
    for cond in conditions:
        proc = tmp = None
        base_url = url
        if base_url is None:
            proc, base_url, tmp = _start_server(get_settings().data_dir)
        _check_loopback(base_url)
        try:
            if cond == "idle":
                load = _load()
                res = measure(base_url, user, password, path_, runs)
            else:
                with cpu_hog(os.cpu_count() or 2):
                    time.sleep(1.0)
                    load = _load()
                    res = measure(base_url, user, password, path_, runs)
        finally:
            if proc is not None:
                proc.terminate()
                proc.wait(timeout=30)
            if tmp is not None:
                shutil.rmtree(tmp, ignore_errors=True)
        res["load_at_start"] = load
        results[cond] = res

    table = Table(title=f"Dashboard first paint after sign-in ({runs} runs each, {path_})")
    for col in (
        "condition",
        "cold paint s",
        "warm paint median s",
        "warm paint max s",
        "API alone s",
        "paint / API",
        "seen by driver s",
        "all panels s",
        "load",
    ):
        table.add_column(col, justify="left" if col == "condition" else "right")
    for cond, r in results.items():
        table.add_row(
            cond,
            f"{r['cold_first_paint_s']:.2f}",
            f"{r['warm_first_paint_median_s']:.2f}",
            f"{r['warm_first_paint_max_s']:.2f}",
            f"{r['warm_api_median_s']:.3f}",
            f"{r['ratio_median']:.1f}x" if r["ratio_median"] else "–",
            f"{r['warm_seen_median_s']:.2f}",
            f"{r['warm_all_panels_median_s']:.2f}",
            r["load_at_start"],
        )
    console.print(table)
    idle = results["idle"]
    worst = max(idle["cold_first_paint_s"], idle["warm_first_paint_max_s"])
    console.print(
        f"goal: first paint ≤ {GOAL_S} s after the login answer on the idle machine: "
        f"worst {worst:.2f} s ({'met' if worst <= GOAL_S else 'NOT met'}); "
        f"{idle['api_calls']} API calls; requests before the paint: "
        + ", ".join(idle["runs"][-1]["calls_before_paint"])
    )
    last = idle["runs"][-1]
    console.print(
        f"last idle run, first paint at {last['first_paint_s']:.2f} s; requests (started -> "
        "finished, s after the login answer): "
        + "; ".join(f"{n} {a:.2f}->{b:.2f}" for n, a, b in last["timeline"])
    )
    if json_out:
        json_out.write_text(json.dumps(results, indent=2))
