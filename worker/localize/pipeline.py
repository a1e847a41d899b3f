"""The worker's localize job: decode at N fps, batch, infer, smooth, return trajectory rows.

`localize_video` fills every POINT_SCHEMA column except `session_id` and `ts` (left null for
the caller, who knows the session and its start time); `store_id` is the store's slug and
`source` is "localized". frame_index is the source video frame index, t seconds from video start.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path

import numpy as np
import pyarrow as pa

from backend.domain.spec import StoreSpec
from backend.domain.trajectory import points_table
from worker.localize.artifact import load_artifact
from worker.localize.errors import LocalizationError
from worker.localize.localizer import Localizer
from worker.localize.video import decode_sampled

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

    Stages: decode (the one pass over the video), frames (time inside `on_frame`, i.e.
    playback frames and face detection, measured within the decode pass), infer, smooth, write.
    """
    if sample_fps <= 0:
        raise LocalizationError(f"sample rate must be positive, got {sample_fps}")
    loc = get_localizer(model_dir)
    _check_store(store, loc.art.store)
    times: dict[str, float] = {}
    t0 = time.perf_counter()
    progress(0.0, "decode")
    sink_s = 0.0

    def timed_sink(idx: int, t: float, frame: np.ndarray) -> None:
        nonlocal sink_s
        s0 = time.perf_counter()
        assert on_frame is not None
        on_frame(idx, t, frame)
        sink_s += time.perf_counter() - s0

    dec = decode_sampled(
        Path(video_path),
        sample_fps,
        loc.art.input_hw,
        lambda f: progress(30.0 * f, "decode"),
        on_frame=timed_sink if on_frame is not None else None,
    )
    times["decode"] = time.perf_counter() - t0 - sink_s
    times["frames"] = sink_s

    t0 = time.perf_counter()
    progress(30.0, "infer")
    n = len(dec.frames)
    feats = np.empty((n, 0), np.float32)
    chunks = []
    for s in range(0, n, batch_size):
        chunks.append(loc.features(dec.frames[s : s + batch_size], batch_size))
        progress(30.0 + 50.0 * min(1.0, (s + batch_size) / n), "infer")
    feats = np.concatenate(chunks)
    _, obs, _ = loc.observations(feats)
    times["infer"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    progress(80.0, "smooth")
    # Sampling is uniform in time, so one step is 1/sample_fps (or the video's own step if slower).
    dt = float(np.median(np.diff(dec.t))) if n > 1 else 1.0 / sample_fps
    track = loc.smooth(obs, dt)
    times["smooth"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    progress(95.0, "write")
    table = points_table(
        store_id=store.slug,
        frame_index=dec.frame_index,
        t=dec.t,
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
