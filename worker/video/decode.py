"""The one frame sampler and the one decoder every stage uses.

Rule: frame `i` of a video at `fps` is kept when it is the first frame of its sampling slot,
slot(i) = floor(i * sample_fps / fps). So the kept frames are the first of every 1/sample_fps
seconds, decided from the frame index alone (no frame count needed, which containers often
get wrong). Localization, training, the playback frames and face detection all go through
`is_sampled` (via `iter_sampled_frames` or `sample_indices`), so trajectory points and
playback images are the same frames.
"""

from __future__ import annotations

import math
import queue
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

import cv2
import numpy as np

_EPS = 1e-9
T = TypeVar("T")


class DecodeError(ValueError):
    """The video cannot be opened or decoded; the message says why."""


def _slot(index: int, fps: float, sample_fps: float) -> int:
    return math.floor(index * sample_fps / fps + _EPS)


def is_sampled(index: int, fps: float, sample_fps: float) -> bool:
    """Whether source frame `index` is kept when sampling a `fps` video at `sample_fps`."""
    if fps <= 0 or sample_fps <= 0:
        raise ValueError(f"frame rates must be positive (fps={fps}, sample_fps={sample_fps})")
    if index <= 0:
        return index == 0
    return _slot(index, fps, sample_fps) > _slot(index - 1, fps, sample_fps)


def sample_indices(fps: float, frame_count: int, sample_fps: float) -> list[int]:
    """Source frame indices `iter_sampled_frames` keeps from a video of `frame_count` frames."""
    if fps <= 0 or frame_count <= 0:
        return []
    return [i for i in range(frame_count) if is_sampled(i, fps, sample_fps)]


def open_video(path: Path) -> tuple[cv2.VideoCapture, float, int]:
    """An opened capture, its frame rate and its (claimed) frame count; DecodeError if unusable."""
    if not Path(path).exists():
        raise DecodeError(f"video not found: {path}")
    cap = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG)
    if not cap.isOpened():
        raise DecodeError(f"cannot open video {path}: not a readable video file")
    fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
    if not math.isfinite(fps) or fps <= 0 or fps > 1000:
        cap.release()
        raise DecodeError(f"video {path} reports no usable frame rate")
    return cap, fps, int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)


def iter_sampled_frames(path: Path, sample_fps: float) -> Iterator[tuple[int, float, np.ndarray]]:
    """(source frame index, seconds, full-resolution BGR frame) of each sampled frame.

    Reads sequentially; `grab()` skips the pixel conversion of dropped frames.
    """
    if sample_fps <= 0:
        raise ValueError(f"sample rate must be positive, got {sample_fps}")
    cap, fps, _ = open_video(path)
    try:
        idx = 0
        while cap.grab():
            if is_sampled(idx, fps, sample_fps):
                ok, frame = cap.retrieve()
                if not ok or frame is None:
                    break
                yield idx, idx / fps, frame
            idx += 1
    finally:
        cap.release()


AHEAD_BYTES = 128 * 2**20  # full frames a pass may decode ahead of itself: 21 at 1080p, 5 at 4K


def ahead_depth(width: int, height: int, budget: int = AHEAD_BYTES) -> int:
    """How many sampled BGR frames of this size `iter_sampled_ahead` may hold: the memory budget
    over one frame's bytes, between 4 and 32 (a worker shares its host)."""
    frame = max(1, int(width) * int(height) * 3)
    return max(4, min(32, budget // frame))


def iter_sampled_ahead(
    path: Path,
    sample_fps: float,
    prepare: Callable[[np.ndarray], Any],
    depth: int = 32,
) -> Iterator[tuple[int, float, np.ndarray, Any]]:
    """`iter_sampled_frames` decoded on a background thread, ``depth`` sampled frames ahead of
    the caller, with ``prepare(frame)`` (e.g. the resize for the model) done there too:
    (index, seconds, frame, prepared).

    Decoding and the caller's work (the backbone) then run side by side instead of in turns, and
    neither waits for the other's threads to meet: beside another busy process, a stage whose
    threads must all be scheduled before it can go on loses more than its share (docs/
    throughput.md, round 6). OpenCV releases the GIL while it decodes and resizes."""
    return iter_ahead(
        ((i, t, f, prepare(f)) for i, t, f in iter_sampled_frames(path, sample_fps)), depth
    )


def iter_ahead(source: Iterator[T], depth: int = 32) -> Iterator[T]:
    """The items of ``source`` produced on a background thread, up to ``depth`` ahead of the
    caller. An error on the thread (DecodeError included) is raised here, in the caller; a caller
    that stops early (an exception, a ``break``) stops the thread within one item."""
    done = object()
    q: queue.Queue[Any] = queue.Queue(maxsize=max(1, depth))
    stop = threading.Event()

    def put(item: Any) -> bool:
        while not stop.is_set():
            try:
                q.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def produce() -> None:
        try:
            for item in source:
                if not put(item):
                    return
            put(done)
        except BaseException as exc:  # handed to the caller, raised there
            put(_Raised(exc))

    th = threading.Thread(target=produce, name="decode-ahead", daemon=True)
    th.start()
    try:
        while True:
            item = q.get()
            if item is done:
                return
            if isinstance(item, _Raised):
                raise item.exc
            yield item
    finally:
        stop.set()
        th.join()


class _Raised:
    def __init__(self, exc: BaseException) -> None:
        self.exc = exc
