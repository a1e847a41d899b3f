"""Crash-test hooks: with EGOCART_FAULT_AT=<point>, the process named is SIGKILLed at that point.

Used only by the crash-safety tests (tests/reliability/) to kill a worker at an exact stage of a
job, or the API in the middle of an ingest transaction; unset in every real deployment.
"""

from __future__ import annotations

import os
import signal
import time

WORKER_PID_ENV = "EGOCART_WORKER_PID"  # set by the worker in its job children's environment


def worker_pid() -> int:
    """The worker running this job (a job child's parent is the worker's fork server)."""
    raw = os.environ.get(WORKER_PID_ENV, "")
    return int(raw) if raw.isdigit() else os.getppid()


def crash_point(fault_at: str, point: str, *, pid: int | None = None) -> None:
    """SIGKILL `pid` (default: this process) if the configured fault point is `point`."""
    if fault_at and fault_at == point:
        os.kill(pid or os.getpid(), signal.SIGKILL)
        time.sleep(30)  # the signal lands before this returns
