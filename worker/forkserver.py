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
could hold a lock). At start it imports only the light modules every job needs. The first time
a localize job comes it also imports numpy, OpenCV, torch and the localize pipeline (5-10 s,
which every localize job used to pay), with OpenBLAS told to start no thread pool and pyarrow's
allocator no background thread, and checks that it is still one thread (PRELOAD_FOR_KIND). The
job sets torch's and OpenCV's thread counts itself (`apply_thread_limits`), as before.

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

from worker.threads import env_set

log = logging.getLogger("egocart.worker")
REPO_ROOT = Path(__file__).resolve().parents[1]

# What every job child imports before its handler; none of it starts a thread.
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

# Imported by the server the first time a job of this kind comes, before forking it, so that it
# and every later job of the kind start with them loaded: torch, OpenCV and the localize
# pipeline take 5-10 s to import, more than the rest of a short job's start. Kinds not named
# here (the tests' trivial handlers, `map`) never make the server load them.
PRELOAD_FOR_KIND: dict[str, tuple[str, ...]] = {
    "localize": (
        "numpy",
        "cv2",
        "torch",
        "pyarrow",
        "worker.privacy.faces",
        "worker.localize.pipeline",
        "worker.jobs.localize",
    ),
}
# While importing them: OpenBLAS (numpy's and OpenCV's copies) starts its thread pool when it
# loads unless told to use one thread, and pyarrow's jemalloc starts a background thread. A
# process with other threads must not fork (a lock one of them holds stays locked in the child),
# so the server keeps itself to one thread; it checks after every import and, if a thread
# appeared anyway, forks no more (the worker then starts fresh interpreters). The price: numpy's
# own BLAS runs on one thread in a forked job (torch and OpenCV set their pools per job).
PRELOAD_ENV = {"OPENBLAS_NUM_THREADS": "1", "JE_ARROW_MALLOC_CONF": "background_thread:false"}
UNSAFE = "unsafe:"  # how an answer starts when the server can no longer fork
SPAWN_TIMEOUT_S = 120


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
    # Python's `random` reseeds itself in a forked child; numpy's and torch's global generators
    # would otherwise draw the same numbers in every job forked from the server.
    numpy = sys.modules.get("numpy")
    if numpy is not None:
        numpy.random.seed()
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.seed()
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


def thread_count() -> int:
    try:
        return len(os.listdir("/proc/self/task"))
    except OSError:
        return threading.active_count()


def _job_kind(req: dict[str, Any]) -> str:
    try:
        return str(json.loads(req["argv"][1]).get("kind", ""))
    except (IndexError, TypeError, ValueError, AttributeError):
        return ""


def preload_modules(names: tuple[str, ...]) -> str | None:
    """Import `names` in this process, one thread kept; why not, if another thread appeared."""
    with env_set(PRELOAD_ENV):
        for name in names:
            try:
                importlib.import_module(name)
            except Exception as exc:  # the job's child imports it again and reports the error
                log.warning("fork server: importing %s failed: %s", name, exc)
                continue
            n = thread_count()
            if n > 1:
                return f"{UNSAFE} importing {name} left the fork server with {n} threads"
    return None


def serve(
    req_fd: int,
    rep_fd: int,
    preload: tuple[str, ...] = PRELOAD,
    for_kind: dict[str, tuple[str, ...]] = PRELOAD_FOR_KIND,
) -> None:
    """The server's loop: fork a child per request, report each child's end."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the worker decides when to stop
    for name in preload:
        importlib.import_module(name)
    unsafe = None if thread_count() == 1 else f"{UNSAFE} the fork server started with threads"
    loaded_kinds: set[str] = set()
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
                    kind = _job_kind(req)
                    if not unsafe and kind in for_kind and kind not in loaded_kinds:
                        loaded_kinds.add(kind)
                        unsafe = preload_modules(for_kind[kind])
                    if unsafe:
                        _send(rep_fd, {"tag": req["tag"], "error": unsafe})
                        continue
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

    def __init__(self, env: dict[str, str], *, preload_for_kind: bool = True) -> None:
        req_r, self._req_w = os.pipe()
        self._rep_r, rep_w = os.pipe()
        self.proc = subprocess.Popen(
            [
                *(sys.executable, "-m", "worker.forkserver", str(req_r), str(rep_w)),
                "1" if preload_for_kind else "0",
            ],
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
        # The first job of a kind waits while the server imports what it needs (seconds; more
        # on a loaded machine). An answer after this is too late: its child is killed (_read).
        if not event.wait(SPAWN_TIMEOUT_S) or not answer or not isinstance(answer[0], ForkedChild):
            with self._lock:
                self._waiting.pop(tag, None)
                if answer and str(answer[0]).startswith(UNSAFE):
                    self._closed = True  # fresh interpreters from now on
            why = answer[0] if answer else f"no answer in {SPAWN_TIMEOUT_S} s"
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
                            if "pid" in msg:  # too late: the worker started the job elsewhere
                                late = int(msg["pid"])
                                for kill in (os.killpg, os.kill):
                                    with contextlib.suppress(OSError):
                                        kill(late, signal.SIGKILL)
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
    kinds = PRELOAD_FOR_KIND if sys.argv[3:4] != ["0"] else {}
    serve(int(sys.argv[1]), int(sys.argv[2]), for_kind=kinds)
