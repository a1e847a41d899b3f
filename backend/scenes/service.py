"""3D scenes on demand: one viser process per session, reused while it runs, gone when idle."""

from __future__ import annotations

import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from backend.core.settings import REPO_ROOT


class SceneError(RuntimeError):
    """The scene could not be started; the message says why."""


@dataclass
class RunningScene:
    proc: subprocess.Popen[bytes]
    port: int


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_listening(port: int, proc: subprocess.Popen[bytes], timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise SceneError(f"the 3D viewer exited during start-up (code {proc.returncode})")
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                return
        except OSError:
            time.sleep(0.2)
    proc.kill()
    raise SceneError("the 3D viewer did not start in time")


class SceneManager:
    """Starts `worker.scene.viewer` processes and remembers their ports."""

    def __init__(self, *, bind_host: str = "127.0.0.1", idle_exit_s: float = 600.0) -> None:
        self.bind_host, self.idle_exit_s = bind_host, idle_exit_s
        self._scenes: dict[str, RunningScene] = {}
        self._lock = threading.Lock()

    def ensure(
        self, session_id: str, *, store_json: Path, trajectory: Path, frames_dir: Path | None
    ) -> int:
        """The port of this session's running scene, starting one if needed."""
        with self._lock:
            running = self._scenes.get(session_id)
            if running is not None and running.proc.poll() is None:
                return running.port
            port = _free_port()
            cmd = [
                sys.executable,
                "-m",
                "worker.scene.viewer",
                "--store",
                str(store_json),
                "--trajectory",
                str(trajectory),
                "--host",
                self.bind_host,
                "--port",
                str(port),
                "--idle-exit",
                str(self.idle_exit_s),
            ]
            if frames_dir is not None and frames_dir.is_dir():
                cmd += ["--frames", str(frames_dir)]
            proc = subprocess.Popen(
                cmd, cwd=REPO_ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
            )
            _wait_listening(port, proc, timeout=30.0)
            self._scenes[session_id] = RunningScene(proc, port)
            return port

    def port_of(self, session_id: str) -> int | None:
        """The port of the session's scene while it runs (it exits on its own when idle)."""
        with self._lock:
            running = self._scenes.get(session_id)
            if running is None or running.proc.poll() is not None:
                return None
            return running.port

    def stop_all(self) -> None:
        with self._lock:
            for s in self._scenes.values():
                if s.proc.poll() is None:
                    s.proc.terminate()
            for s in self._scenes.values():
                try:
                    s.proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    s.proc.kill()
            self._scenes.clear()
