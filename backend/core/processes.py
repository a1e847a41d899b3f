"""Child processes the CLI starts (the demo's API and worker, the benches' servers)."""

from __future__ import annotations

import subprocess


def stop_processes(procs: list[subprocess.Popen[bytes]], timeout: float = 20.0) -> None:
    """Ask each process to stop, then wait; one that has not stopped in `timeout` s is killed."""
    for p in procs:
        p.terminate()
    for p in procs:
        try:
            p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
