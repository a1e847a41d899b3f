"""`egocart bench job-start`: what starting a job's child costs, forked vs a fresh interpreter.

A real `egocart worker --exit-when-idle` drains N jobs that do nothing but report progress, once
with its job children forked from the pre-imported server (`worker/forkserver.py`) and once
with a fresh interpreter per job (`EGOCART_JOB_FORK_SERVER=0`, the old way), in turns in the
same run, idle and beside a CPU hog of one spinning process per core. Per job: claimed ->
finished as the queue recorded it, which is what every job pays before its handler does
anything. The figure to read is the ratio in the same run.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import click

from worker.jobs.context import JobContext

REPO_ROOT = Path(__file__).resolve().parents[1]
MODES = {"forked": "1", "fresh interpreter": "0"}


def noop(ctx: JobContext) -> None:
    """The bench's job: nothing but its progress report."""
    ctx.progress(100.0, "done", force=True)


def _drain(root: Path, jobs: int, fork_server: str) -> dict[str, float]:
    from sqlalchemy import select

    from backend.core.settings import Settings
    from backend.db.migrate import upgrade
    from backend.db.session import session_scope
    from backend.jobs import queue as q
    from backend.jobs.models import Job

    data = Path(tempfile.mkdtemp(prefix="run-", dir=root))
    env = dict(os.environ)
    env.update(
        {
            "EGOCART_DATA_DIR": str(data),
            "DATABASE_URL": "",
            "EGOCART_JOB_HANDLERS": "noop=worker.jobstart:noop",
            "EGOCART_JOB_POLL_SECONDS": "0.1",
            "EGOCART_JOB_FORK_SERVER": fork_server,
        }
    )
    settings = Settings(data_dir=data, database_url="")
    settings.ensure_dirs()
    upgrade(settings.sqlalchemy_url)
    with session_scope(settings.sqlalchemy_url) as db:
        for _ in range(jobs):
            q.enqueue(db, kind="noop", payload={})
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "backend.cli", "worker", "--exit-when-idle"],
        env=env,
        cwd=REPO_ROOT,
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    wall = time.perf_counter() - t0
    with session_scope(settings.sqlalchemy_url, writes=False) as db:
        rows = list(db.execute(select(Job)).scalars())
    if [j.state for j in rows].count("succeeded") != jobs:
        raise click.ClickException(f"not every job succeeded: {[j.state for j in rows]}")
    per_job = [
        (j.finished_at - j.started_at).total_seconds()
        for j in rows
        if j.finished_at is not None and j.started_at is not None
    ]
    return {"wall_s": wall, "median_s": statistics.median(per_job), "max_s": max(per_job)}


@click.command()
@click.option("--jobs", default=20, show_default=True, help="Jobs per worker run.")
@click.option("--rounds", default=2, show_default=True, help="Runs per mode and condition.")
@click.option("--hog/--no-hog", default=True, show_default=True, help="Also run beside a CPU hog.")
@click.option("--json", "json_out", type=click.Path(path_type=Path, dir_okay=False))
def bench_jobstart(jobs: int, rounds: int, hog: bool, json_out: Path | None) -> None:
    """Per-job start cost: children forked from the pre-imported server vs fresh interpreters."""
    from rich.console import Console
    from rich.table import Table

    from backend.loadtest.hog import cpu_hog
    from worker.threads import usable_cpus

    console = Console()
    conditions = ["idle"] + (["hog"] if hog else [])
    results: dict[tuple[str, str], list[dict[str, float]]] = {}
    with tempfile.TemporaryDirectory(prefix="egocart-jobstart-") as tmp:
        root = Path(tmp)
        for cond in conditions:
            for r in range(rounds):
                order = list(MODES) if r % 2 == 0 else list(reversed(MODES))

                def one_round(order: list[str] = order, cond: str = cond, r: int = r) -> None:
                    for mode in order:
                        res = _drain(root, jobs, MODES[mode])
                        results.setdefault((cond, mode), []).append(res)
                        console.print(
                            f"  {cond} round {r + 1} {mode}: {jobs} jobs in {res['wall_s']:.1f} s,"
                            f" median {res['median_s']:.2f} s a job"
                        )

                if cond == "hog":
                    with cpu_hog(usable_cpus()):
                        one_round()
                else:
                    one_round()
    table = Table(title=f"job start: {jobs} no-op jobs a run, {rounds} runs each, median per job")
    for col in (
        "condition",
        "mode",
        "s per job (median)",
        "worst job s",
        "wall s per run",
        "ratio",
    ):
        table.add_column(col, justify="left" if col in ("condition", "mode") else "right")
    summary: dict[str, Any] = {}
    for cond in conditions:
        base = statistics.median(x["median_s"] for x in results[(cond, "fresh interpreter")])
        for mode in MODES:
            rs = results[(cond, mode)]
            med = statistics.median(x["median_s"] for x in rs)
            summary[f"{cond}/{mode}"] = {"median_s": med, "runs": rs, "ratio": med / base}
            table.add_row(
                cond,
                mode,
                f"{med:.2f}",
                f"{max(x['max_s'] for x in rs):.2f}",
                f"{statistics.median(x['wall_s'] for x in rs):.1f}",
                f"{med / base:.2f}x",
            )
    console.print(table)
    if json_out is not None:
        json_out.write_text(json.dumps(summary, indent=2))
    with open("/proc/loadavg") as fh:
        console.print(f"load average at the end: {fh.read().split()[0]}")
