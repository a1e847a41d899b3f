"""Each job slot gets a deliberate share of the cores: two slots on two cores never oversubscribe."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from backend.db.migrate import upgrade
from backend.db.session import session_scope
from backend.jobs import queue as q
from tests.conftest import make_settings, settings_env
from worker.threads import slot_threads, usable_cpus


def test_slots_split_the_cores(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("EGOCART_JOB_THREADS", raising=False)
    assert slot_threads(1, cpus=2) == 2
    assert slot_threads(2, cpus=2) == 1
    assert slot_threads(4, cpus=2) == 1, "never zero threads"
    assert slot_threads(3, cpus=8) == 2
    monkeypatch.setenv("EGOCART_JOB_THREADS", "3")
    assert slot_threads(2, cpus=2) == 3, "an operator's explicit count wins"


@pytest.mark.parametrize("concurrency", [2])
def test_job_children_run_with_the_slot_thread_count(tmp_path: Path, concurrency: int) -> None:
    s = make_settings(
        tmp_path / "data",
        job_handlers="threads=tests.support.jobs:report_threads",
    )
    upgrade(s.sqlalchemy_url)
    out = tmp_path / "threads.json"
    with session_scope(s.sqlalchemy_url) as db:
        q.enqueue(db, kind="threads", payload={"out": str(out)})
    env = settings_env(s)
    env.pop("EGOCART_JOB_THREADS", None)
    env["OMP_NUM_THREADS"] = "7"  # a stray setting in the worker's own environment
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "backend.cli",
            "worker",
            "--exit-when-idle",
            "--concurrency",
            str(concurrency),
        ],
        env=env,
        capture_output=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr.decode()[-2000:]
    info = json.loads(out.read_text())
    want = max(1, usable_cpus() // concurrency)
    assert info == {"torch": want, "cv2": want, "omp": str(want), "wait_policy": "PASSIVE"}
