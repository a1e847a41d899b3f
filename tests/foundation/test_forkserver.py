"""Job children fork from the worker's pre-imported server: each still starts as a fresh child
did (its own process group, the worker's environment of that moment, the memory cap, the
worker's pid for crash tests), a child that dies is a crash that is retried, and the fresh
interpreter per job is still there when the server is switched off."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from backend.db.migrate import upgrade
from backend.db.session import session_scope
from backend.jobs import queue as q
from backend.jobs.models import Job
from tests.conftest import REPO, make_settings, settings_env

HANDLERS = ",".join(
    f"{name}=tests.support.jobs:{name}"
    for name in ("report_process", "die_once", "leave_a_temp_dir")
)


def _worker(env: dict[str, str]) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-m", "backend.cli", "worker", "--exit-when-idle"],
        env=env,
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )


@pytest.mark.parametrize("fork_server", [True, False], ids=["forked", "fresh-interpreter"])
def test_a_job_child_starts_as_a_fresh_one_did(tmp_path: Path, fork_server: bool) -> None:
    s = make_settings(tmp_path / "data", job_handlers=HANDLERS)
    upgrade(s.sqlalchemy_url)
    outs = [tmp_path / f"job{i}.json" for i in range(2)]
    with session_scope(s.sqlalchemy_url) as db:
        for out in outs:
            q.enqueue(db, kind="report_process", payload={"out": str(out)})
    env = settings_env(s)
    env["EGOCART_JOB_FORK_SERVER"] = "1" if fork_server else "0"
    env["EGOCART_JOB_MEMORY_LIMIT_MB"] = "3000"
    env["EGOCART_TEST_MARKER"] = "from-the-worker"
    worker = _worker(env)
    _, err = worker.communicate(timeout=300)
    assert worker.returncode == 0, err.decode()[-2000:]
    infos = [json.loads(out.read_text()) for out in outs]
    assert len({i["pid"] for i in infos}) == 2, "one process per job"
    for info in infos:
        assert info["pgid"] == info["pid"], "a job child leads its own process group"
        assert info["rlimit_as_mb"] == 3000
        assert info["worker_pid"] == str(worker.pid)
        assert info["marker"] == "from-the-worker"
        assert Path(info["cwd"]) == REPO
        assert info["argv0"] == "child.py"
        if fork_server:
            assert info["ppid"] != worker.pid, "forked by the server, not started by the worker"
        else:
            assert info["ppid"] == worker.pid
    if fork_server:
        assert infos[0]["ppid"] == infos[1]["ppid"], "both forked by the one server"
    with session_scope(s.sqlalchemy_url) as db:
        assert {j.state for j in db.query(Job).all()} == {"succeeded"}


def test_localize_jobs_fork_with_torch_loaded_from_a_one_thread_server(tmp_path: Path) -> None:
    """The server imports torch and the localize pipeline for the first localize job, so later
    ones skip the import; it stays one thread; each job still gets its own thread count and its
    own random numbers. Other kinds never make it load them."""
    handlers = f"{HANDLERS},localize=tests.support.jobs:report_process"
    s = make_settings(tmp_path / "data", job_handlers=handlers)
    upgrade(s.sqlalchemy_url)
    other, *localize = [tmp_path / f"job{i}.json" for i in range(3)]
    with session_scope(s.sqlalchemy_url) as db:
        q.enqueue(db, kind="report_process", payload={"out": str(other)})
        for out in localize:
            q.enqueue(db, kind="localize", payload={"out": str(out)})
    env = settings_env(s)
    env["EGOCART_JOB_THREADS"] = "1"
    worker = _worker(env)
    _, err = worker.communicate(timeout=300)
    assert worker.returncode == 0, err.decode()[-2000:]
    first = json.loads(other.read_text())
    assert not first["torch_loaded"], "a job of another kind does not make the server load torch"
    infos = [json.loads(out.read_text()) for out in localize]
    assert first["ppid"] == infos[0]["ppid"] == infos[1]["ppid"], "all forked by the one server"
    for info in infos:
        assert info["torch_loaded"]
        assert info["parent_threads"] == 1, "the server forks with no other thread"
        assert info["torch_threads"] == 1, "the slot's thread count, set in the job"
    assert infos[0]["numpy_draw"] != infos[1]["numpy_draw"]
    assert infos[0]["torch_draw"] != infos[1]["torch_draw"]


def test_a_forked_child_that_dies_is_a_crash_and_is_retried(tmp_path: Path) -> None:
    s = make_settings(tmp_path / "data", job_handlers=HANDLERS, job_backoff_seconds=0.0)
    upgrade(s.sqlalchemy_url)
    log = tmp_path / "runs.log"
    with session_scope(s.sqlalchemy_url) as db:
        jid = q.enqueue(db, kind="die_once", payload={"log": str(log)}).id
    worker = _worker(settings_env(s))
    _, err = worker.communicate(timeout=300)
    assert worker.returncode == 0, err.decode()[-2000:]
    with session_scope(s.sqlalchemy_url) as db:
        job = db.get(Job, jid)
        assert job is not None
        assert (job.state, job.attempts) == ("succeeded", 2)
    assert log.read_text().split() == ["done", str(jid), "2"]
    assert "(exit -9)" in err.decode(), "the worker saw the crash"


@pytest.mark.parametrize("fork_server", [True, False], ids=["forked", "fresh-interpreter"])
def test_what_a_job_leaves_for_interpreter_exit_is_cleaned_up(
    tmp_path: Path, fork_server: bool
) -> None:
    s = make_settings(tmp_path / "data", job_handlers=HANDLERS)
    upgrade(s.sqlalchemy_url)
    log = tmp_path / "left.log"
    with session_scope(s.sqlalchemy_url) as db:
        q.enqueue(db, kind="leave_a_temp_dir", payload={"log": str(log)})
    env = settings_env(s)
    env["EGOCART_JOB_FORK_SERVER"] = "1" if fork_server else "0"
    worker = _worker(env)
    _, err = worker.communicate(timeout=300)
    assert worker.returncode == 0, err.decode()[-2000:]
    left = Path(log.read_text().strip())
    assert left.name.startswith("egocart-left-")
    assert not left.exists(), "the job's unclosed TemporaryDirectory was not removed at exit"


def test_the_job_start_bench_times_both_ways_in_one_run(tmp_path: Path) -> None:
    out = tmp_path / "jobstart.json"
    proc = subprocess.run(
        [
            *(sys.executable, "-m", "backend.cli", "bench", "job-start"),
            *("--jobs", "3", "--rounds", "1", "--no-hog", "--json", str(out)),
        ],
        cwd=REPO,
        env={**settings_env(make_settings(tmp_path / "unused")), "COLUMNS": "160"},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "forked" in proc.stdout and "fresh" in proc.stdout
    res = json.loads(out.read_text())
    assert set(res) == {"idle/forked", "idle/fresh interpreter"}
    assert res["idle/fresh interpreter"]["ratio"] == 1.0
    for row in res.values():
        assert len(row["runs"]) == 1 and row["median_s"] > 0
    # forking from the pre-imported server skips the interpreter start and the imports
    assert res["idle/forked"]["median_s"] < res["idle/fresh interpreter"]["median_s"]
