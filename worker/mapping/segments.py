"""Reconstruct a run's segments side by side: each segment is its own SfM problem (COLMAP's
incremental mapper is one thread whatever it is given), so a job with two cores maps two segments
at once, each on one thread, instead of one segment on two threads that the mapper cannot use.

The result is the same as one after the other: a segment's reconstruction depends only on its
own keyframes, and every process runs COLMAP on one thread with the same seed.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

from worker.mapping.camera import Intrinsics
from worker.mapping.reconstruct import SfmSettings, SubModel, reconstruct
from worker.threads import apply_thread_limits, env_set, thread_env


@dataclass(frozen=True)
class SegmentJob:
    """One segment of a run: its keyframe images and video frame indices, where COLMAP works."""

    images: list[Path]
    frames: list[int]
    work: Path
    cam: Intrinsics
    depth_dir: Path | None
    settings: SfmSettings


def _run(job: SegmentJob) -> tuple[list[SubModel], list[str]]:
    lines: list[str] = []
    subs = reconstruct(
        job.images, job.frames, job.work, job.cam, job.depth_dir,
        threads=1, log=lines.append, settings=job.settings,
    )  # fmt: skip
    return subs, lines


SEGMENT_THREADS_ENV = "EGOCART_SEGMENT_THREADS"


def segment_threads() -> int:
    """Threads a segment process gives OpenMP, BLAS and OpenCV (COLMAP's own pool stays at one):
    1 unless EGOCART_SEGMENT_THREADS says otherwise (``egocart bench map-cores`` compares)."""
    raw = os.environ.get(SEGMENT_THREADS_ENV, "").strip()
    return int(raw) if raw.isdigit() and int(raw) > 0 else 1


def _init_child(threads: int) -> None:
    apply_thread_limits(threads)


class SegmentPool:
    """``processes`` segments reconstructed at once (1: in this process, one after the other).

    The processes are spawned, not forked (a job process may hold threads and locks), when the
    first run needs them, and kept for the job's later runs."""

    def __init__(self, processes: int) -> None:
        self.processes = max(1, int(processes))
        self._ex: ProcessPoolExecutor | None = None

    def __enter__(self) -> SegmentPool:
        return self

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None:
        if self._ex is not None:
            self._ex.shutdown(wait=True, cancel_futures=True)
            self._ex = None

    def run(
        self,
        jobs: list[SegmentJob],
        log: Callable[[str], None] | None = None,
        done: Callable[[int, int], None] | None = None,
    ) -> list[list[SubModel]]:
        """Each job's sub-models, in the jobs' order; ``done(k, n)`` after each finished one."""
        n = len(jobs)
        if self.processes == 1 or n <= 1:
            out = []
            for k, job in enumerate(jobs):
                subs, lines = _run(job)
                self._replay(lines, log)
                out.append(subs)
                if done:
                    done(k + 1, n)
            return out
        threads = segment_threads()
        if self._ex is None:
            self._ex = ProcessPoolExecutor(
                self.processes,
                mp_context=mp.get_context("spawn"),
                initializer=_init_child,
                initargs=(threads,),
            )
        # a spawned process starts with that many threads for OpenMP, BLAS and OpenCV (read when
        # they load, before an initializer could set them): spawn copies the environment on submit
        with env_set(thread_env(threads)):
            futures = [self._ex.submit(_run, job) for job in jobs]
        pending: set[Future[tuple[list[SubModel], list[str]]]] = set(futures)
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in finished:
                f.result()  # a failed segment fails the job now, not after the others
            if done:
                done(n - len(pending), n)
        out = []
        for f in futures:
            subs, lines = f.result()
            self._replay(lines, log)
            out.append(subs)
        return out

    @staticmethod
    def _replay(lines: list[str], log: Callable[[str], None] | None) -> None:
        if log is not None:
            for line in lines:
                log(line)
