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


def write_trajectory(ctx: JobContext) -> None:
    """Finish a session like the localize job does: Parquet hand-off, then mark it written."""
    from datetime import UTC, datetime

    import numpy as np
    import pyarrow as pa

    from backend.db.session import session_scope
    from backend.domain.trajectory import POINT_SCHEMA, write_parquet_atomic
    from backend.sessions.models import CartSession

    p = ctx.job.payload
    n, sid, offset = int(p["n"]), str(p["session_id"]), float(p.get("offset", 0.0))
    t = np.arange(n) / 3.0
    start = datetime(2026, 12, 1, 9, tzinfo=UTC)
    table = pa.table(
        {
            "session_id": [sid] * n,
            "store_id": [p["store_id"]] * n,
            "frame_index": np.arange(n, dtype=np.int32),
            "t": t,
            "ts": pa.array([start.timestamp() * 1e6 + x * 1e6 for x in t], pa.int64()).cast(
                pa.timestamp("us", tz="UTC")
            ),
            "x": (1 + offset + t % 5).astype(np.float32),
            "y": np.full(n, 2.0, np.float32),
            "u": np.ones(n, np.float32),
            "v": np.zeros(n, np.float32),
            "heading_deg": np.zeros(n, np.float32),
            "zone_id": np.zeros(n, np.int16),
            "zone_confidence": np.ones(n, np.float32),
            "position_sigma_m": np.full(n, 0.3, np.float32),
            "source": ["localized"] * n,
        },
        schema=POINT_SCHEMA,
    )
    path = ctx.settings.trajectories_dir / f"{sid}.parquet"
    write_parquet_atomic(table, path)
    with session_scope(ctx.settings.sqlalchemy_url) as db:
        s = db.get(CartSession, sid)
        assert s is not None
        s.status = "written"
        s.trajectory_path = str(path.relative_to(ctx.settings.data_dir))
        s.frames = n


def report_threads(ctx: JobContext) -> None:
    """Write the thread pools this job child runs with (torch, OpenCV, OpenMP env) to a file."""
    import json

    import cv2
    import torch

    info = {
        "torch": torch.get_num_threads(),
        "cv2": cv2.getNumThreads(),
        "omp": os.environ.get("OMP_NUM_THREADS"),
        "wait_policy": os.environ.get("OMP_WAIT_POLICY"),
    }
    with open(ctx.job.payload["out"], "w") as fh:
        json.dump(info, fh)


def report_process(ctx: JobContext) -> None:
    """Write what this job child's process looks like (parent, group, limits, environment)."""
    import json
    import resource
    import sys

    info = {
        "pid": os.getpid(),
        "ppid": os.getppid(),
        "pgid": os.getpgid(0),
        "rlimit_as_mb": resource.getrlimit(resource.RLIMIT_AS)[0] // (1024 * 1024),
        "worker_pid": os.environ.get("EGOCART_WORKER_PID"),
        "marker": os.environ.get("EGOCART_TEST_MARKER"),
        "cwd": os.getcwd(),
        "argv0": os.path.basename(sys.argv[0]),
        # what the job found already imported, and how it is set up
        "torch_loaded": "torch" in sys.modules,
        "parent_threads": len(os.listdir(f"/proc/{os.getppid()}/task")),
    }
    if info["torch_loaded"]:
        import numpy as np
        import torch

        info["torch_threads"] = torch.get_num_threads()
        info["numpy_draw"] = float(np.random.random())
        info["torch_draw"] = float(torch.rand(1).item())
    with open(ctx.job.payload["out"], "w") as fh:
        json.dump(info, fh)


def die_once(ctx: JobContext) -> None:
    """Kill its own process on the first attempt (a crash), succeed on the next."""
    import signal

    if ctx.job.attempts <= 1:
        os.kill(os.getpid(), signal.SIGKILL)
    _append(ctx.job.payload["log"], f"done {ctx.job.id} {ctx.job.attempts}\n")


_KEPT: list[object] = []


def leave_a_temp_dir(ctx: JobContext) -> None:
    """Create a TemporaryDirectory and never close it: interpreter exit must remove it."""
    import tempfile

    tmp = tempfile.TemporaryDirectory(prefix="egocart-left-")
    _append(ctx.job.payload["log"], f"{tmp.name}\n")
    _KEPT.append(tmp)  # alive until the process exits
