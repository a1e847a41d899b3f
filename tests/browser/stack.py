"""A real EgoCart stack for browser tests: migrated data dir, demo store, API and worker processes."""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import os
import shutil
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from backend.core.settings import Settings
from backend.db.migrate import upgrade
from backend.db.session import session_scope
from backend.stores.service import register_store_dir
from tests.conftest import REPO, make_settings, settings_env

CACHE = Path(os.environ.get("EGOCART_BROWSER_CACHE", "/tmp/egocart-browser-cache"))
STORE_ID = "demo"
SAMPLE_FPS = 1.0


def _egocart(*args: str, env: dict[str, str] | None = None, timeout: float = 900) -> None:
    subprocess.run(
        [sys.executable, "-m", "backend.cli", *args],
        check=True,
        env=env,
        cwd=REPO,
        timeout=timeout,
        stdout=subprocess.DEVNULL,
    )


def _code_key(*folders: str) -> str:
    """A short hash of the sources that produce a cached artefact, so edits rebuild it."""
    h = hashlib.sha256()
    for folder in folders:
        for f in sorted((REPO / folder).rglob("*.py")):
            h.update(f.relative_to(REPO).as_posix().encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:12]


def demo_store_dir() -> Path:
    """The tiny demo store (store.json, plans, one session video), generated once and cached."""
    out = CACHE / f"store-tiny-seed1-{_code_key('worker/sim')}"
    with _building(out):
        if not (out / "manifest.json").is_file():
            tmp = _own_tmp(out)
            _egocart("demo-store", "generate", "--out", str(tmp), "--preset", "tiny", "--seed", "1")
            _publish(tmp, out)
    return out


@contextlib.contextmanager
def _building(out: Path) -> Iterator[None]:
    """Hold `out`'s lock file while checking for it and building it: the suite's two xdist
    workers (and a second test run beside this one) wait for one build instead of each
    rendering or training the same artefact."""
    CACHE.mkdir(parents=True, exist_ok=True)
    with open(CACHE / f"{out.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def _own_tmp(out: Path) -> Path:
    """A build folder of this process only: two test runs sharing the cache (two checkouts, or
    a rerun beside a run) once deleted each other's half-written store under one `.tmp` name."""
    tmp = out.with_name(f"{out.name}.tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    return tmp


def _publish(tmp: Path, out: Path) -> None:
    """Move a finished build into place; if another process got there first, keep theirs."""
    try:
        tmp.rename(out)
    except OSError:
        if not out.is_dir():
            raise
        shutil.rmtree(tmp, ignore_errors=True)


def demo_model_dir(store_dir: Path) -> Path | None:
    """A quickly trained localization model for the tiny store, cached; None if training fails."""
    key = _code_key("worker/localize", "worker/train")
    out = CACHE / f"model-{store_dir.name}-{key}"
    with _building(out):
        if not (out / "metrics.json").is_file():
            tmp = _own_tmp(out)
            # few epochs: the browser story needs a finished session, not the best accuracy
            args = ["train", "--store", STORE_ID, "--data", str(store_dir), "--epochs", "8"]
            args += ["--augment", "1", "--out", str(tmp), "--no-register"]
            try:
                _egocart(*args, env={**os.environ, "EGOCART_DATA_DIR": str(CACHE / "train-data")})
            except (subprocess.CalledProcessError, subprocess.TimeoutExpired):
                shutil.rmtree(tmp, ignore_errors=True)
                return None
            _publish(tmp, out)
    return out


def register_model(settings: Settings, model_dir: Path) -> None:
    """Make the cached model the store's active version in this data dir."""
    import json

    from backend.modelversions.service import register_model_version

    metrics = json.loads((model_dir / "metrics.json").read_text())
    with session_scope(settings.sqlalchemy_url) as db:
        register_model_version(db, store_id=STORE_ID, path=str(model_dir), metrics=metrics)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def prepare_data_dir(data_dir: Path, store_dir: Path, *, simulated: int) -> Settings:
    """Migrate, register the demo store and a week of simulated sessions."""
    import backend.demo as demo

    settings = make_settings(data_dir)
    upgrade(settings.sqlalchemy_url)
    with session_scope(settings.sqlalchemy_url) as db:
        register_store_dir(db, source_dir=store_dir, stores_root=settings.stores_dir)
    demo.ensure_demo_accounts(settings)
    if simulated:
        # the dashboard needs many sessions; fewer than `egocart demo` makes keeps tests quick
        demo.SIMULATED_SESSIONS = simulated
        demo.register_simulated_sessions(settings, store_dir, seed=3)
    return settings


@dataclass
class Stack:
    settings: Settings
    port: int
    procs: list[subprocess.Popen[bytes]] = field(default_factory=list)
    logs: list[Path] = field(default_factory=list)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self) -> None:
        env = settings_env(self.settings)
        env.pop("EGOCART_JOB_HANDLERS", None)
        # one sampled frame per second keeps the upload story well inside the test budget
        env["EGOCART_SAMPLE_FPS"] = str(SAMPLE_FPS)
        log_dir = self.settings.data_dir / "logs"
        log_dir.mkdir(exist_ok=True)
        for name, args in (
            ("serve", ["serve", "--host", "127.0.0.1", "--port", str(self.port)]),
            ("worker", ["worker"]),
        ):
            log = log_dir / f"{name}.log"
            self.logs.append(log)
            self.procs.append(
                subprocess.Popen(
                    [sys.executable, "-m", "backend.cli", *args],
                    env=env,
                    cwd=REPO,
                    stdout=log.open("wb"),
                    stderr=subprocess.STDOUT,
                )
            )
        self.wait_healthy()
        self.wait_ingested()

    def wait_ingested(self, timeout: float = 180) -> None:
        """Wait until the API has ingested every session registered before the start: the
        stories read the simulated week from the dashboard, and the API ingests it in the
        background. On a loaded machine a story once found 40 of the 60 sessions there."""
        from sqlalchemy import func, select

        from backend.sessions.models import CartSession, SessionStatus

        deadline = time.monotonic() + timeout
        while True:
            with session_scope(self.settings.sqlalchemy_url) as db:
                waiting = db.execute(
                    select(func.count())
                    .select_from(CartSession)
                    .where(CartSession.status == SessionStatus.written.value)
                ).scalar_one()
            if waiting == 0:
                return
            if time.monotonic() > deadline:
                raise RuntimeError(f"{waiting} sessions still not ingested after {timeout} s")
            self._check_api_alive()
            time.sleep(0.3)

    def _check_api_alive(self) -> None:
        if self.procs[0].poll() is not None:
            raise RuntimeError(f"the API exited:\n{self.logs[0].read_text()[-3000:]}")

    def wait_healthy(self, timeout: float = 60) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self._check_api_alive()
            try:
                with urllib.request.urlopen(f"{self.url}/api/health", timeout=2) as r:
                    if r.status == 200:
                        return
            except (urllib.error.URLError, ConnectionError, TimeoutError):
                pass
            time.sleep(0.3)
        raise RuntimeError(f"the API did not answer /api/health in {timeout} s")

    def stop(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                p.terminate()
        for p in self.procs:
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=5)
