"""`make demo` while another instance runs: it says which one and exits non-zero, touching nothing."""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from pathlib import Path

from tests.conftest import REPO


def _demo(data: Path, port: int) -> subprocess.CompletedProcess[str]:
    env = {"PATH": "/usr/bin:/bin", "PYTHONPATH": str(REPO), "HOME": str(data)}
    env |= {"EGOCART_DATA_DIR": str(data), "EGOCART_PORT": str(port), "DATABASE_URL": ""}
    return subprocess.run(
        [sys.executable, "-m", "backend.cli", "demo"],
        env=env,
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_demo_refuses_a_port_another_server_holds(tmp_path: Path) -> None:
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        run = _demo(tmp_path / "data", port)
    assert run.returncode != 0
    assert f"port {port}" in run.stderr and "already in use" in run.stderr, run.stderr
    assert "is running at" not in run.stdout
    assert not (tmp_path / "data" / "demo-store").exists(), "nothing was prepared"


def test_demo_refuses_an_analytics_db_another_process_holds(tmp_path: Path) -> None:
    data = tmp_path / "data"
    data.mkdir()
    db = data / "analytics.duckdb"
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import duckdb, sys, time; c = duckdb.connect(sys.argv[1]); print('held', flush=True);"
            " time.sleep(120)",
            str(db),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        t0 = time.monotonic()
        run = _demo(data, _free_port())
        assert run.returncode != 0
        assert "locked by another process" in run.stderr and str(db) in run.stderr, run.stderr
        assert time.monotonic() - t0 < 60, "it stops at once, before preparing anything"
        assert not (data / "demo-store").exists()
    finally:
        holder.kill()
        holder.wait()
