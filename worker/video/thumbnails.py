"""Playback frames: the sampled frames, faces blurred, small JPEGs under data/frames/<session>/.

The localize job feeds `PlaybackWriter.add` from its single decode pass (the same frames the
trajectory has, see worker.video.decode); `write_session_frames` decodes a video on its own.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np

from worker.privacy.faces import blur_faces
from worker.video.decode import iter_sampled_frames

THUMB_WIDTH = 320
MAX_QUEUED = 96  # playback frames waiting for the blur thread (about 22 MB at 320x240)


def thumbnail(frame: np.ndarray) -> np.ndarray:
    """The frame at the playback width (never enlarged)."""
    h, w = frame.shape[:2]
    if w <= THUMB_WIDTH:
        return frame
    return cv2.resize(
        frame, (THUMB_WIDTH, round(h * THUMB_WIDTH / w)), interpolation=cv2.INTER_AREA
    )


class PlaybackWriter:
    """Collects blurred JPEGs in `<out_dir>.tmp`; `commit` replaces `out_dir` atomically.

    Face detection and JPEG encoding run on `workers` background threads (OpenCV releases the
    GIL), so they overlap the caller's decoding, inference and smoothing instead of adding to
    them; `commit` waits for the last frame. Face detection is most of a localize job's CPU
    time (docs/throughput.md), so a job gives it as many threads as it has cores.
    """

    def __init__(self, out_dir: Path, workers: int = 1) -> None:
        self.out_dir = Path(out_dir)
        self.tmp = self.out_dir.with_name(self.out_dir.name + ".tmp")
        shutil.rmtree(self.tmp, ignore_errors=True)
        self.tmp.mkdir(parents=True)
        self.index: list[dict[str, object]] = []
        self.faces = 0
        self.seconds = 0.0  # time spent blurring and encoding (on the threads), for the benches
        self.waited = 0.0  # time `add` waited for room in the queue (blurring is behind)
        self._lock = threading.Lock()
        self._pool = ThreadPoolExecutor(max_workers=max(1, workers), thread_name_prefix="playback")
        self._pending: list[Future[None]] = []
        # At most this many frames wait for the thread: a long video must not queue all of its
        # frames in memory (an hour at 3 fps is 10,800 of them) when blurring is the slower side.
        self._room = threading.BoundedSemaphore(MAX_QUEUED)

    def add(self, idx: int, t: float, frame: np.ndarray) -> None:
        # Resize here: the queue then holds small frames, never full-resolution ones.
        small = thumbnail(frame)
        if small is frame:
            small = frame.copy()  # the caller may reuse its buffer
        if not self._room.acquire(blocking=False):
            w0 = time.perf_counter()
            self._room.acquire()
            self.waited += time.perf_counter() - w0
        try:
            fut = self._pool.submit(self._write, idx, t, small)
        except BaseException:
            self._room.release()
            raise
        fut.add_done_callback(lambda _f: self._room.release())
        self._pending.append(fut)

    def _write(self, idx: int, t: float, frame: np.ndarray) -> None:
        t0 = time.perf_counter()
        blurred, k = blur_faces(frame)
        ok, buf = cv2.imencode(".jpg", blurred, [cv2.IMWRITE_JPEG_QUALITY, 80])
        if not ok:
            raise ValueError(f"could not encode frame {idx}")
        (self.tmp / f"{idx:07d}.jpg").write_bytes(buf.tobytes())
        with self._lock:
            self.faces += k
            self.index.append({"frame_index": idx, "t": round(t, 4), "faces_blurred": k})
            self.seconds += time.perf_counter() - t0

    def _drain(self) -> None:
        try:
            for f in self._pending:
                f.result()
        finally:
            self._pending = []
            self._pool.shutdown(wait=True)

    def commit(self) -> dict[str, int]:
        self._drain()
        self.index.sort(key=lambda e: int(e["frame_index"]))  # type: ignore[call-overload]
        (self.tmp / "index.json").write_text(json.dumps(self.index))
        if self.out_dir.exists():
            shutil.rmtree(self.out_dir)
        os.replace(self.tmp, self.out_dir)
        return {"frames": len(self.index), "faces_blurred": self.faces}

    def abort(self) -> None:
        for f in self._pending:
            f.cancel()
        with contextlib.suppress(Exception):
            self._drain()
        shutil.rmtree(self.tmp, ignore_errors=True)


def write_session_frames(
    video: Path,
    out_dir: Path,
    *,
    sample_fps: float,
    progress: Callable[[float], None] | None = None,
    total: int | None = None,
) -> dict[str, int]:
    """Decode `video` and write its blurred playback frames and an index (atomically)."""
    writer = PlaybackWriter(out_dir)
    try:
        for n, (idx, t, frame) in enumerate(iter_sampled_frames(video, sample_fps), start=1):
            writer.add(idx, t, frame)
            if progress and total and n % 10 == 0:
                progress(min(1.0, n / total))
    except BaseException:
        writer.abort()
        raise
    return writer.commit()
