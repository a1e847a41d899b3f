"""The worker's localize job: decode at N fps, batch, infer, smooth, return trajectory rows.

`localize_video` fills every POINT_SCHEMA column except `session_id` and `ts` (left null for
the caller, who knows the session and its start time); `store_id` is the store's slug and
`source` is "localized". frame_index is the source video frame index, t seconds from video start.
"""

from __future__ import annotations

import contextlib
import functools
import os
import time
from collections.abc import Callable, Generator
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa

from backend.domain.spec import StoreSpec
from backend.domain.trajectory import points_table
from worker.localize.artifact import load_artifact
from worker.localize.errors import LocalizationError
from worker.localize.localizer import Localizer
from worker.localize.smoother import single_threaded
from worker.localize.video import resize_for_model
from worker.video.decode import (
    DecodeError,
    ahead_depth,
    iter_sampled_ahead,
    iter_sampled_frames,
    open_video,
)

ProgressFn = Callable[[float, str], None]
# Called with (source frame index, seconds, full-resolution BGR frame) for every sampled frame
# of the one decode pass, e.g. worker.video.thumbnails.PlaybackWriter.add.
FrameSink = Callable[[int, float, np.ndarray], None]


def _silent(percent: float, stage: str) -> None:
    pass


@lru_cache(maxsize=4)
def _cached_localizer(model_dir: str, mtime: float) -> Localizer:
    return Localizer(load_artifact(Path(model_dir)))


def get_localizer(model_dir: Path) -> Localizer:
    """A Localizer for a model directory, reused while the directory is unchanged."""
    p = Path(model_dir)
    if not p.is_dir():
        raise LocalizationError(
            f"no localization model at {p}: train one for this store with `egocart train`"
        )
    return _cached_localizer(str(p.resolve()), p.stat().st_mtime)


def _check_store(store: StoreSpec, model_store: StoreSpec) -> None:
    if len(store.zones) != len(model_store.zones):
        raise LocalizationError(
            f"the model was trained for store {model_store.slug!r} with {len(model_store.zones)} zones, "
            f"but store {store.slug!r} has {len(store.zones)}; retrain the store's model"
        )


def decode_ahead_enabled() -> bool:
    """Whether the localize pass decodes on its own thread (``EGOCART_DECODE_AHEAD=0``: in turns
    with the backbone, as before round 6 of docs/throughput.md; the bench compares both)."""
    return os.environ.get("EGOCART_DECODE_AHEAD", "1").strip() != "0"


def _frames(
    path: Path, sample_fps: float, input_hw: tuple[int, int], depth: int, ahead: bool
) -> Generator[tuple[int, float, np.ndarray, np.ndarray], None, None]:
    """(index, seconds, frame, frame resized for the model) of each sampled frame; decoded up to
    ``depth`` frames ahead on a thread of its own when ``ahead``."""
    if ahead:
        yield from iter_sampled_ahead(
            path, sample_fps, functools.partial(resize_for_model, resize_hw=input_hw), depth
        )
        return
    for i, t, img in iter_sampled_frames(path, sample_fps):
        yield i, t, img, resize_for_model(img, input_hw)


def localize_video_timed(
    video_path: Path,
    *,
    store: StoreSpec,
    model_dir: Path,
    sample_fps: float,
    progress: ProgressFn = _silent,
    batch_size: int = 64,
    on_frame: FrameSink | None = None,
) -> tuple[pa.Table, dict[str, float]]:
    """localize_video plus the seconds spent in each stage.

    Stages: decode (the one pass over the video), frames (time inside `on_frame`: handing the
    frame to the playback writer), infer (the backbone, batch by batch inside the same pass, then
    the heads and retrieval), smooth, write.
    """
    if sample_fps <= 0:
        raise LocalizationError(f"sample rate must be positive, got {sample_fps}")
    loc = get_localizer(model_dir)
    _check_store(store, loc.art.store)
    times = {"decode": 0.0, "frames": 0.0, "infer": 0.0}
    progress(0.0, "decode")
    # One streaming pass: each sampled frame goes to `on_frame` (playback frames and face
    # detection, which run on the sink's own threads) and, batch by batch, through the backbone
    # while the video is still being decoded, so the cores are busy with both at once instead of
    # decoding everything, then inferring, then waiting for the face blur.
    feats: list[np.ndarray] = []
    batch: list[np.ndarray] = []
    index: list[int] = []

    def flush() -> None:
        s0 = time.perf_counter()
        feats.append(loc.features(batch, batch_size))
        batch.clear()
        times["infer"] += time.perf_counter() - s0

    t_loop = time.perf_counter()
    ahead = decode_ahead_enabled()
    # Decoding on its own thread, the backbone takes one torch thread during the pass: the other
    # core decodes and blurs faces. Two torch threads beside the decoder made the pass slower
    # (their fork/join waits for a core the decoder holds; docs/throughput.md, round 6).
    pass_threads = single_threaded() if ahead else contextlib.nullcontext()
    try:
        cap, fps, total = open_video(Path(video_path))
        size = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        cap.release()
        frames = _frames(Path(video_path), sample_fps, loc.art.input_hw, ahead_depth(*size), ahead)
        # closed on the way out, an error included: the decoding thread stops with the pass
        with pass_threads, contextlib.closing(frames):
            for i, t, img, small in frames:
                if on_frame is not None:
                    s0 = time.perf_counter()
                    on_frame(i, t, img)
                    times["frames"] += time.perf_counter() - s0
                batch.append(small)
                index.append(i)
                if len(batch) == batch_size:
                    flush()
                    if total > 0:
                        progress(min(80.0, 80.0 * i / total), "infer")
            if batch:
                flush()
    except DecodeError as exc:
        raise LocalizationError(str(exc)) from exc
    progress(80.0, "infer")  # also for a video shorter than one batch
    if not index:
        raise LocalizationError(f"video {video_path} has no decodable frames")
    times["decode"] = time.perf_counter() - t_loop - times["frames"] - times["infer"]

    t0 = time.perf_counter()
    n = len(index)
    frame_index = np.asarray(index, np.int64)
    t_s = frame_index / fps
    _, obs, _ = loc.observations(np.concatenate(feats))
    times["infer"] += time.perf_counter() - t0

    t0 = time.perf_counter()
    progress(80.0, "smooth")
    # Sampling is uniform in time, so one step is 1/sample_fps (or the video's own step if slower).
    dt = float(np.median(np.diff(t_s))) if n > 1 else 1.0 / sample_fps
    track = loc.smooth(obs, dt)
    times["smooth"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    progress(95.0, "write")
    table = points_table(
        store_id=store.slug,
        frame_index=frame_index,
        t=t_s,
        xy=track.xy,
        uv=track.uv,
        zone_id=track.zone_id,
        zone_confidence=track.zone_confidence,
        position_sigma_m=track.position_sigma_m,
        source="localized",
    )
    times["write"] = time.perf_counter() - t0
    progress(100.0, "write")
    return table, times


def localize_video(
    video_path: Path,
    *,
    store: StoreSpec,
    model_dir: Path,
    sample_fps: float,
    progress: ProgressFn,
    on_frame: FrameSink | None = None,
) -> pa.Table:
    """Trajectory of one video with the store's model (see the module docstring for columns)."""
    table, _ = localize_video_timed(
        video_path,
        store=store,
        model_dir=model_dir,
        sample_fps=sample_fps,
        progress=progress,
        on_frame=on_frame,
    )
    return table
