"""What a job handler sees: its job, the settings, progress reporting and cancellation."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from backend.core.faults import crash_point, worker_pid
from backend.core.settings import Settings
from backend.jobs.queue import ClaimedJob, JobQueue


@dataclass
class JobContext:
    job: ClaimedJob
    worker_id: str
    settings: Settings
    queue: JobQueue
    _last_progress: float = field(default=0.0, repr=False)

    def progress(self, percent: float, stage: str, *, force: bool = False) -> None:
        """Report progress; throttled to a few writes per second."""
        # Crash tests: the worker (our parent) dies at this stage; we die with it.
        crash_point(self.settings.fault_at, stage, pid=worker_pid())
        now = time.monotonic()
        if force or now - self._last_progress >= 0.25:
            self._last_progress = now
            self.queue.set_progress(self.job.id, self.worker_id, percent, stage)
