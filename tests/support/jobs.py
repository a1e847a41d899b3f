"""A job kind for queue tests: it logs its start and its completion to a file."""

from __future__ import annotations

import os
import time

from worker.jobs.context import JobContext


def _append(path: str, line: str) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    try:
        os.write(fd, line.encode())
    finally:
        os.close(fd)


def record(ctx: JobContext) -> None:
    log = ctx.job.payload["log"]
    _append(log, f"start {ctx.job.id} {os.getpid()}\n")
    sleep = float(ctx.job.payload.get("sleep", 0.0))
    steps = max(1, int(sleep / 0.1))
    for i in range(steps):
        if sleep:
            time.sleep(sleep / steps)
        ctx.progress(100.0 * (i + 1) / steps, "working")
    _append(log, f"done {ctx.job.id} {os.getpid()}\n")
