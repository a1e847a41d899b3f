"""Thread counts per job slot, set on purpose so slots (and the API beside them) do not thrash.

A worker with `concurrency` slots on a machine with C usable cores gives each job child
max(1, C // concurrency) threads for torch, OpenMP/MKL/OpenBLAS and OpenCV, and makes OpenMP
threads sleep instead of spin while they wait (a spinning waiter steals the core another slot or
the API needs). EGOCART_JOB_THREADS, when set, overrides the computed count.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator

ENV_KEY = "EGOCART_JOB_THREADS"


def usable_cpus() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def slot_threads(concurrency: int, cpus: int | None = None) -> int:
    """Threads one job child gets when `concurrency` jobs share `cpus` cores."""
    override = os.environ.get(ENV_KEY, "").strip()
    if override.isdigit() and int(override) > 0:
        return int(override)
    return max(1, (cpus or usable_cpus()) // max(1, concurrency))


def slot_threads_now() -> int:
    """The threads this job process was given (EGOCART_JOB_THREADS), else the usable cores."""
    return slot_threads(1)


def thread_env(threads: int) -> dict[str, str]:
    """Environment for a child process that should use `threads` threads (read at import)."""
    n = str(max(1, int(threads)))
    return {
        ENV_KEY: n,
        "OMP_NUM_THREADS": n,
        "MKL_NUM_THREADS": n,
        "OPENBLAS_NUM_THREADS": n,
        "NUMEXPR_NUM_THREADS": n,
        "OMP_WAIT_POLICY": "PASSIVE",
    }


def apply_thread_limits(threads: int | None = None) -> int:
    """Set OpenCV's pool, and torch's if torch is loaded, in this process; the environment
    variables cover what loads later (torch reads OMP_NUM_THREADS when it starts)."""
    n = max(1, int(slot_threads_now() if threads is None else threads))
    for key, value in thread_env(n).items():
        os.environ.setdefault(key, value)
    import cv2

    cv2.setNumThreads(n)
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(n)
        # Allowed only before any parallel work ran in this process; later calls keep the pool.
        with contextlib.suppress(RuntimeError):
            torch.set_num_interop_threads(1)
    return n


@contextlib.contextmanager
def env_set(values: dict[str, str]) -> Iterator[None]:
    """``values`` in os.environ for the block (what a process started inside it inherits),
    then the variables as they were."""
    saved = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
