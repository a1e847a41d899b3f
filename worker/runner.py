"""The worker: claim jobs, run each in a child process with a timeout, keep the lease alive."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from backend.core.faults import WORKER_PID_ENV
from backend.core.settings import Settings
from backend.jobs.queue import Beat, ClaimedJob, JobQueue
from worker.child import EXIT_FAILED, EXIT_OK, EXIT_RETRY
from worker.forkserver import REPO_ROOT, ForkedChild, ForkServer, child_preexec
from worker.threads import slot_threads, thread_env

log = logging.getLogger("egocart.worker")


class Worker:
    """One worker process running up to `concurrency` jobs at a time."""

    def __init__(self, settings: Settings, *, worker_id: str | None = None) -> None:
        self.settings = settings
        self.worker_id = worker_id or f"{socket.gethostname()}:{os.getpid()}"
        self.queue = JobQueue(
            settings.sqlalchemy_url,
            lease_seconds=settings.job_lease_seconds,
            backoff_seconds=settings.job_backoff_seconds,
        )
        self._stop = threading.Event()
        self.jobs_done = 0
        self._forkserver: ForkServer | None = None

    def stop(self) -> None:
        self._stop.set()

    def run(self, *, max_jobs: int | None = None, exit_when_idle: bool = False) -> None:
        """Run slots until stopped (or until idle / max_jobs, for tests and scripts)."""
        if self.settings.job_fork_server:
            # From this (the main) thread: the server dies with the thread that started it.
            self._forkserver = ForkServer(
                self.child_env(), preload_for_kind=self.settings.job_preload
            )
        try:
            self._run_slots(max_jobs, exit_when_idle)
        finally:
            if self._forkserver is not None:
                self._forkserver.close()
                self._forkserver = None

    def _run_slots(self, max_jobs: int | None, exit_when_idle: bool) -> None:
        slots = [
            threading.Thread(
                target=self._slot,
                args=(i, max_jobs, exit_when_idle),
                name=f"slot-{i}",
                daemon=True,
            )
            for i in range(self.settings.worker_concurrency)
        ]
        for t in slots:
            t.start()
        try:
            while any(t.is_alive() for t in slots):
                for t in slots:
                    t.join(timeout=0.5)
        except KeyboardInterrupt:
            self.stop()
            for t in slots:
                t.join()

    def _slot(self, index: int, max_jobs: int | None, exit_when_idle: bool) -> None:
        slot_id = f"{self.worker_id}/{index}"
        while not self._stop.is_set():
            if max_jobs is not None and self.jobs_done >= max_jobs:
                return
            try:
                job = self.queue.claim(slot_id)
            except Exception:
                log.exception("claim failed; retrying")
                self._stop.wait(self.settings.job_poll_seconds)
                continue
            if job is None:
                if exit_when_idle:
                    return
                self._stop.wait(self.settings.job_poll_seconds)
                continue
            self.run_job(job, slot_id)
            self.jobs_done += 1

    def run_job(self, job: ClaimedJob, worker_id: str) -> None:
        """Run one claimed job in a child process and record how it ended."""
        log.info("job %s (%s) attempt %s: starting", job.id, job.kind, job.attempts)
        with tempfile.TemporaryDirectory(prefix="egocart-job-") as tmp:
            result_path = Path(tmp) / "result.txt"
            args = [json.dumps(dataclasses.asdict(job)), worker_id, str(result_path)]
            proc = self._start_child(args)
            outcome = self._supervise(proc, job, worker_id)
            message = result_path.read_text() if result_path.exists() else ""
        self._record(job, worker_id, proc.returncode, outcome, message)

    def _start_child(self, args: list[str]) -> subprocess.Popen[bytes] | ForkedChild:
        """The job's child: forked from the pre-imported server, or a fresh interpreter."""
        env = self.child_env()
        limit_mb = self.settings.job_memory_limit_mb
        server = self._forkserver
        if server is not None and server.alive():
            try:
                return server.spawn(args, env=env, cwd=str(REPO_ROOT), memory_limit_mb=limit_mb)
            except OSError as exc:
                log.warning("fork server failed (%s); starting the job's process directly", exc)
        return subprocess.Popen(
            [sys.executable, "-m", "worker.child", *args],
            env=env,
            cwd=str(REPO_ROOT),
            preexec_fn=lambda: child_preexec(limit_mb),
        )

    def child_env(self) -> dict[str, str]:
        """The job child's environment: this repo importable, threads sized for one slot."""
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(
            filter(None, [str(REPO_ROOT), env.get("PYTHONPATH", "")])
        )
        env.update(thread_env(slot_threads(self.settings.worker_concurrency)))
        env[WORKER_PID_ENV] = str(os.getpid())  # whom a crash test's fault point kills
        return env

    def _supervise(
        self, proc: subprocess.Popen[bytes] | ForkedChild, job: ClaimedJob, worker_id: str
    ) -> str:
        deadline = time.monotonic() + self.settings.job_timeout_seconds
        beat = self.settings.job_heartbeat_seconds
        while True:
            try:
                proc.wait(timeout=beat)
                return "exited"
            except subprocess.TimeoutExpired:
                pass
            if time.monotonic() > deadline:
                self._kill(proc)
                return "timeout"
            try:
                state = self.queue.heartbeat(job.id, worker_id)
            except Exception:
                log.exception("heartbeat failed for job %s", job.id)
                continue
            if state is Beat.cancel:
                self._kill(proc)
                return "cancelled"
            if state is Beat.lost:
                self._kill(proc)
                return "lost"
            if self._stop.is_set():
                # Stopping (SIGTERM, Ctrl-C): end the child now; the job goes back to the queue.
                self._kill(proc)
                return "stopped"

    @staticmethod
    def _kill(proc: subprocess.Popen[bytes] | ForkedChild) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()

    def _record(
        self, job: ClaimedJob, worker_id: str, code: int | None, outcome: str, message: str
    ) -> None:
        q = self.queue
        if outcome == "lost":
            log.warning("job %s: lease lost; another worker owns it now", job.id)
        elif outcome == "cancelled":
            q.mark_cancelled(job.id, worker_id)
        elif outcome == "timeout":
            q.fail(
                job.id,
                worker_id,
                f"timed out after {self.settings.job_timeout_seconds:.0f} s",
                retryable=False,
            )
        elif outcome == "stopped":
            q.fail(job.id, worker_id, "the worker was stopped", retryable=True)
        elif code == EXIT_OK:
            q.succeed(job.id, worker_id)
        elif code == EXIT_FAILED:
            q.fail(job.id, worker_id, message or "failed", retryable=False)
        elif code == EXIT_RETRY:
            q.fail(job.id, worker_id, message or "failed", retryable=True)
        else:
            why = (
                f"killed by signal {-code}"
                if code is not None and code < 0
                else f"exit code {code}"
            )
            q.fail(job.id, worker_id, f"the job's process crashed ({why})", retryable=True)
        log.info("job %s: %s (exit %s) %s", job.id, outcome, code, message[:200])
