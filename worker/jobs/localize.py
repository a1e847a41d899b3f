"""The localize job: probe, decode, localize with the store's active model, hand off Parquet."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pyarrow as pa

from backend.core.faults import crash_point, worker_pid
from backend.db.session import session_scope
from backend.domain.trajectory import assign_session, write_parquet_atomic
from backend.modelversions.service import get_active_model_version
from backend.sessions.models import CartSession, SessionStatus
from backend.stores.service import get_store_spec
from backend.videos.models import Video
from backend.videos.service import localized_session_id, video_path
from worker.jobs.context import JobContext
from worker.jobs.errors import JobFailed
from worker.video.decode import iter_sampled_frames
from worker.video.probe import VideoRejected, probe
from worker.video.thumbnails import PlaybackWriter


def run(ctx: JobContext) -> None:
    settings = ctx.settings
    url = settings.sqlalchemy_url
    ctx.progress(1, "probe", force=True)
    with session_scope(url, writes=False) as db:
        video = db.get(Video, ctx.job.video_id) if ctx.job.video_id else None
        if video is None:
            raise JobFailed("the job's video no longer exists")
        path = video_path(settings, video)
        if path is None or not path.is_file():
            raise JobFailed(
                "the raw video file is gone (deleted after retention?); upload it again"
            )
        store_id = video.store_id
        sid = ctx.job.session_id or localized_session_id(video.sha256)
    # Probe outside any transaction: decoding an untrusted file must not hold SQLite's write
    # lock, and _fail_session's own unit of work would wait on it until "database is locked".
    try:
        info = probe(
            path,
            max_pixels=settings.max_video_pixels,
            max_seconds=settings.max_video_seconds,
            sample_fps=settings.sample_fps,
        )
    except VideoRejected as exc:
        _fail_session(url, sid, str(exc))
        raise JobFailed(str(exc)) from exc
    with session_scope(url) as db:
        video = db.get(Video, ctx.job.video_id)
        if video is None:
            raise JobFailed("the job's video no longer exists")
        video.container, video.codec = info.container, info.codec
        video.fps, video.frame_count = info.fps, info.frame_count
        video.width, video.height, video.duration_s = info.width, info.height, info.duration_s
        session = db.get(CartSession, sid)
        if session is None:
            session = CartSession(
                id=sid,
                store_id=store_id,
                video_id=video.id,
                start_ts=video.recorded_at or video.uploaded_at,
            )
            db.add(session)
        session.status = SessionStatus.processing.value
        session.error = None
        start_ts = session.start_ts
        spec = get_store_spec(db, store_id)
        model = get_active_model_version(db, store_id=store_id)
        model_dir = Path(model.path) if model else None
        model_id = model.id if model else None

    if model_dir is None:
        # Check that the video decodes, so the person learns about both problems at once.
        n = _decode_check(path, settings.sample_fps, ctx)
        msg = (
            f"no localization model for this store ({store_id!r}); the video decoded fine "
            f"({n} sampled frames). Train one with `egocart train --store {store_id}`."
        )
        _fail_session(url, sid, msg)
        raise JobFailed(msg)

    from worker.localize.errors import LocalizationError
    from worker.localize.pipeline import localize_video
    from worker.threads import apply_thread_limits

    threads = apply_thread_limits()  # torch is loaded now: size its pool for this slot

    # One decode pass: each sampled frame goes to the model and, at playback size with faces
    # blurred, into the session's frame folder (the same frames as the trajectory's points).
    # Face detection gets the slot's threads beside the backbone's: it is the larger share.
    playback = PlaybackWriter(settings.frames_dir / sid, workers=threads)
    try:
        table = localize_video(
            path,
            store=spec,
            model_dir=model_dir,
            sample_fps=settings.sample_fps,
            progress=lambda p, stage: ctx.progress(2 + 0.93 * p, stage),
            on_frame=playback.add,
        )
    except LocalizationError as exc:
        playback.abort()
        _fail_session(url, sid, str(exc))
        raise JobFailed(str(exc)) from exc
    except BaseException:
        playback.abort()
        raise
    ctx.progress(96, "frames", force=True)
    frames = playback.commit()
    ctx.progress(97, "write", force=True)
    table = assign_session(
        table, session_id=sid, store_id=store_id, start=start_ts, source="localized"
    )
    out = write_parquet_atomic(table, settings.trajectories_dir / f"{sid}.parquet")
    crash_point(settings.fault_at, "written", pid=worker_pid())
    summary = {**_summary(table), **frames}
    with session_scope(url) as db:
        session = db.get(CartSession, sid)
        assert session is not None
        session.status = SessionStatus.written.value
        session.trajectory_path = str(out.relative_to(settings.data_dir))
        session.model_version_id = model_id
        session.frames = table.num_rows
        session.duration_s = summary["duration_s"]
        session.distance_m = summary["distance_m"]
        session.summary = summary
    ctx.progress(100, "write", force=True)


def _decode_check(path: Path, sample_fps: float, ctx: JobContext) -> int:
    n = 0
    try:
        for n, (_idx, _t, _frame) in enumerate(iter_sampled_frames(path, sample_fps), start=1):
            if n % 20 == 0:
                ctx.progress(min(90.0, 2 + n / 10), "decode")
    except ValueError as exc:
        raise JobFailed(f"the video could not be decoded: {exc}") from exc
    if n == 0:
        raise JobFailed("no frame could be decoded from the video")
    return n


def _fail_session(url: str, sid: str, message: str) -> None:
    with session_scope(url) as db:
        s = db.get(CartSession, sid)
        if s is not None:
            s.status = SessionStatus.failed.value
            s.error = message


def _summary(table: pa.Table) -> dict[str, float | int]:
    """Frames, duration and distance travelled."""
    x = table.column("x").to_numpy(zero_copy_only=False).astype(np.float64)
    y = table.column("y").to_numpy(zero_copy_only=False).astype(np.float64)
    t = table.column("t").to_numpy(zero_copy_only=False)
    dist = float(np.hypot(np.diff(x), np.diff(y)).sum()) if len(x) > 1 else 0.0
    duration = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    return {
        "frames": int(table.num_rows),
        "duration_s": duration,
        "distance_m": dist if math.isfinite(dist) else 0.0,
    }


__all__ = ["run"]
