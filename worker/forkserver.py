"""A pre-imported parent for job children: each job forks from it instead of starting Python.

A job child used to be a fresh `python -m worker.child`: every job paid the interpreter start
and the imports of pydantic-settings, SQLAlchemy and the queue before its handler ran (about
1 s on an idle 2-core machine, about 3 s under load; the test suite runs hundreds of jobs). The
worker now starts this server once, from its main thread, with the job children's environment;
the server imports those modules once and forks one child per job. What a child sees is what
the fresh interpreter saw: its own process group, death with its parent, the address-space
limit, the environment and working directory the worker sent with the job, and
`worker.child.main` as its entry point. The worker supervises it as before (timeout, heartbeat,
cancel, SIGKILL of its process group); the server reaps it and reports its exit status.

The server is single-threaded (it forks; a forking process must not have other threads that
could hold a lock) and imports nothing that starts threads or reads the thread settings: no
numpy, no torch, no OpenCV. Those stay in the job, after `apply_thread_limits`.

Protocol, one JSON object per line: the worker writes {"tag", "argv", "env", "cwd",
"memory_limit_mb"}; the server answers {"tag", "pid"} once forked (or {"tag", "error"}) and
{"pid", "code"} when the child has ended (code as `subprocess.Popen.returncode`: negative for
a signal). The server exits when the worker closes its request pipe, or dies with the worker.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import importlib
import json
import logging
import os
import resource
import select
import signal
import subprocess
import sys
import threading
import traceback
from pathlib import Path
from typing import Any

log = logging.getLogger("egocart.worker")
REPO_ROOT = Path(__file__).resolve().parents[1]

# What every job child imports before its handler; none of it starts a thread or loads numpy.
PRELOAD = (
    "backend.core.settings",
    "backend.jobs.queue",
    "worker.jobs.context",
    "worker.jobs.errors",
    "worker.jobs.registry",
    "worker.threads",
    "worker.child",
)
EXIT_INTERNAL = 70  # the forked child failed before or outside worker.child.main


def die_with_parent() -> None:
    """PR_SET_PDEATHSIG: SIGKILL this process when the thread that started it ends."""
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGKILL)
    except OSError:
        pass


def child_preexec(memory_limit_mb: int) -> None:
    """In a job child: die with the parent, cap the address space, own process group."""
    die_with_parent()
    limit = memory_limit_mb * 1024 * 1024
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    os.setpgrp()


# --------------------------------------------------------------------------- the server


def _send(fd: int, msg: dict[str, Any]) -> None:
    data = (json.dumps(msg) + "\n").encode()
    while data:
        data = data[os.write(fd, data) :]


def _run_child(req: dict[str, Any], server_pid: int) -> int:
    child_preexec(int(req["memory_limit_mb"]))
    if os.getppid() != server_pid:  # the server died between fork and prctl
        return EXIT_INTERNAL
    os.environ.clear()
    os.environ.update(req["env"])
    os.chdir(req["cwd"])
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    import worker.child

    sys.argv = [str(worker.child.__file__), *req["argv"][1:]]
    return worker.child.main(sys.argv)


def _fork(req: dict[str, Any], req_fd: int, rep_fd: int) -> int:
    server_pid = os.getpid()
    pid = os.fork()
    if pid:
        return pid
    code = EXIT_INTERNAL
    try:
        os.close(req_fd)
        os.close(rep_fd)
        code = _run_child(req, server_pid)
    except BaseException:
        traceback.print_exc()
    finally:
        # What a fresh interpreter does at exit, for what the job registered (atexit hooks,
        # weakref finalizers such as an unclosed TemporaryDirectory's), then flush.
        with contextlib.suppress(BaseException):
            atexit._run_exitfuncs()
        with contextlib.suppress(BaseException):
            sys.stdout.flush()
            sys.stderr.flush()
        os._exit(code)
    return 0  # not reached


def serve(req_fd: int, rep_fd: int, preload: tuple[str, ...] = PRELOAD) -> None:
    """The server's loop: fork a child per request, report each child's end."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the worker decides when to stop
    for name in preload:
        importlib.import_module(name)
    children: set[int] = set()
    buf = b""
    open_ = True
    while open_ or children:
        if open_:
            # with no child to reap, wait for the next request without waking up
            ready, _, _ = select.select([req_fd], [], [], 0.02 if children else None)
            if ready:
                chunk = os.read(req_fd, 65536)
                if not chunk:
                    open_ = False  # the worker is gone or done: end the children it left
                    for pid in children:
                        with contextlib.suppress(ProcessLookupError):
                            os.killpg(pid, signal.SIGKILL)
                buf += chunk
                while b"\n" in buf:
                    line, buf = buf.split(b"\n", 1)
                    req = json.loads(line)
                    try:
                        pid = _fork(req, req_fd, rep_fd)
                    except OSError as exc:
                        _send(rep_fd, {"tag": req["tag"], "error": str(exc)})
                        continue
                    children.add(pid)
                    _send(rep_fd, {"tag": req["tag"], "pid": pid})
        else:
            select.select([], [], [], 0.02)
        while children:
            try:
                pid, status = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                children.clear()
                break
            if pid == 0:
                break
            children.discard(pid)
            with contextlib.suppress(OSError):
                _send(rep_fd, {"pid": pid, "code": os.waitstatus_to_exitcode(status)})


# --------------------------------------------------------------------------- the worker side


def _server_preexec() -> None:
    die_with_parent()
    os.setpgrp()  # a Ctrl-C at the worker's terminal is the worker's to handle


class ForkedChild:
    """A job child forked by the server, with the part of `subprocess.Popen` the worker uses."""

    def __init__(self, pid: int, argv: list[str]) -> None:
        self.pid = pid
        self.args = argv
        self.returncode: int | None = None
        self._done = threading.Event()

    def _ended(self, code: int) -> None:
        self.returncode = code
        self._done.set()

    def poll(self) -> int | None:
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        if not self._done.wait(timeout):
            raise subprocess.TimeoutExpired(self.args, timeout or 0.0)
        assert self.returncode is not None
        return self.returncode


class ForkServer:
    """The worker's handle on its fork server (start it from the worker's main thread)."""

    def __init__(self, env: dict[str, str]) -> None:
        req_r, self._req_w = os.pipe()
        self._rep_r, rep_w = os.pipe()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "worker.forkserver", str(req_r), str(rep_w)],
            env=env,
            cwd=str(REPO_ROOT),
            pass_fds=(req_r, rep_w),
            preexec_fn=_server_preexec,
        )
        os.close(req_r)
        os.close(rep_w)
        self._lock = threading.Lock()
        self._tag = 0
        self._waiting: dict[int, tuple[threading.Event, list[Any], list[str]]] = {}
        self._children: dict[int, ForkedChild] = {}
        self._closed = False
        self._reader = threading.Thread(target=self._read, name="forkserver-reader", daemon=True)
        self._reader.start()

    def alive(self) -> bool:
        return not self._closed and self.proc.poll() is None

    def spawn(
        self, argv: list[str], *, env: dict[str, str], cwd: str, memory_limit_mb: int
    ) -> ForkedChild:
        """Fork a job child; OSError when the server cannot (the caller starts one itself)."""
        event = threading.Event()
        answer: list[Any] = []
        with self._lock:
            if not self.alive():
                raise OSError("the fork server is not running")
            self._tag += 1
            tag = self._tag
            self._waiting[tag] = (event, answer, argv)
            req = {
                "tag": tag,
                "argv": ["worker.child", *argv],
                "env": env,
                "cwd": cwd,
                "memory_limit_mb": memory_limit_mb,
            }
            try:
                _send(self._req_w, req)
            except OSError:
                self._waiting.pop(tag, None)
                raise
        if not event.wait(30) or not answer or not isinstance(answer[0], ForkedChild):
            with self._lock:
                self._waiting.pop(tag, None)
            why = answer[0] if answer else "no answer in 30 s"
            raise OSError(f"the fork server could not start the job: {why}")
        child: ForkedChild = answer[0]
        return child

    def _read(self) -> None:
        buf = b""
        while True:
            try:
                chunk = os.read(self._rep_r, 65536)
            except OSError:
                chunk = b""
            if not chunk:
                break
            buf += chunk
            while b"\n" in buf:
                line, buf = buf.split(b"\n", 1)
                msg = json.loads(line)
                ended: ForkedChild | None = None
                with self._lock:
                    if "tag" in msg:
                        waiting = self._waiting.pop(int(msg["tag"]), None)
                        if waiting is None:
                            continue
                        event, answer, argv = waiting
                        if "pid" in msg:
                            child = ForkedChild(int(msg["pid"]), argv)
                            self._children[child.pid] = child
                            answer.append(child)
                        else:
                            answer.append(str(msg.get("error", "unknown error")))
                        event.set()
                        continue
                    ended = self._children.pop(int(msg["pid"]), None)
                if ended is not None:
                    ended._ended(int(msg["code"]))
        # The server is gone: its children died with it (PDEATHSIG). Their jobs end as crashes.
        with self._lock:
            self._closed = True
            left = list(self._children.values())
            self._children.clear()
            for event, _, _ in self._waiting.values():
                event.set()
        for child in left:
            child._ended(-signal.SIGKILL)

    def close(self) -> None:
        """Stop the server (it ends any child still running) and wait for it."""
        with self._lock:
            self._closed = True
            with contextlib.suppress(OSError):
                os.close(self._req_w)
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self._reader.join(timeout=5)
        with contextlib.suppress(OSError):
            os.close(self._rep_r)


if __name__ == "__main__":
    serve(int(sys.argv[1]), int(sys.argv[2]))
