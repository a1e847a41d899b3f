"""Accept an uploaded video: dedupe by checksum, store it, and queue its localization."""

from __future__ import annotations

import os
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.core.settings import Settings
from backend.jobs import queue
from backend.jobs.models import Job
from backend.sessions.models import CartSession, SessionStatus
from backend.stores.models import Store
from backend.videos.models import Video
from backend.videos.sniff import describe_unknown, sniff_container
from backend.videos.upload import ReceivedUpload, UploadError, discard

EXTENSIONS = {"mp4": "mp4", "mov": "mov", "webm": "webm", "mkv": "mkv", "avi": "avi"}


@dataclass
class Accepted:
    video: Video
    job: Job | None
    session: CartSession | None
    created: bool


NO_MODEL_MESSAGE = (
    "store {store!r} has no localization model yet, so its videos cannot be localized: "
    "upload mapping videos on the store page (or run `egocart map --store {store} VIDEO...`), "
    "accept the placement and train a model first"
)


def _has_active_model(db: Session, store_id: str) -> bool:
    from backend.modelversions.service import get_active_model_version

    return get_active_model_version(db, store_id=store_id) is not None


def localized_session_id(sha256: str) -> str:
    """A video's localized session id: one per video, so a rerun replaces it."""
    return f"loc-{sha256[:24]}"


def find_by_sha256(db: Session, sha256: str) -> Video | None:
    return db.execute(select(Video).where(Video.sha256 == sha256)).scalar_one_or_none()


def latest_job_for_video(db: Session, video_id: str) -> Job | None:
    return db.execute(
        select(Job).where(Job.video_id == video_id).order_by(Job.id.desc()).limit(1)
    ).scalar_one_or_none()


def store_usage_bytes(db: Session, store_id: str) -> int:
    """Bytes of raw video a store keeps on disk."""
    total = db.execute(
        select(func.coalesce(func.sum(Video.size_bytes), 0)).where(
            Video.store_id == store_id, Video.raw_deleted_at.is_(None)
        )
    ).scalar_one()
    return int(total)


def accept_upload(
    db: Session,
    *,
    settings: Settings,
    upload: ReceivedUpload,
    store_id: str,
    recorded_at: datetime | None,
    user_id: int | None,
) -> Accepted:
    """Check, store and register an upload; the same bytes again return the existing video."""
    try:
        store = db.get(Store, store_id)
        if store is None:
            raise UploadError(f"no store {store_id!r}", 404)
        if upload.size == 0:
            raise UploadError("the file is empty", 422)
        if settings.upload_requires_model and not _has_active_model(db, store_id):
            raise UploadError(NO_MODEL_MESSAGE.format(store=store_id), 409)
        container = sniff_container(upload.head)
        if container is None:
            raise UploadError(f"not a supported video: {describe_unknown(upload.head)}", 415)
        existing = find_by_sha256(db, upload.sha256)
        if existing is not None:
            discard(upload)
            job = latest_job_for_video(db, existing.id)
            session = db.get(CartSession, localized_session_id(existing.sha256))
            return Accepted(existing, job, session, created=False)
        quota = store.quota_bytes or settings.store_quota_bytes
        if store_usage_bytes(db, store_id) + upload.size > quota:
            raise UploadError(f"store {store_id!r} is over its storage quota of {quota} bytes", 413)
    except UploadError:
        discard(upload)
        raise

    assert upload.temp_path is not None
    settings.videos_dir.mkdir(parents=True, exist_ok=True)
    final = settings.videos_dir / f"{upload.sha256}.{EXTENSIONS[container]}"
    os.replace(upload.temp_path, final)
    video = Video(
        store_id=store_id,
        sha256=upload.sha256,
        size_bytes=upload.size,
        original_name=upload.filename or "upload",
        storage_path=str(final.relative_to(settings.data_dir)),
        container=container,
        recorded_at=recorded_at,
        uploaded_by=user_id,
    )
    db.add(video)
    db.flush()
    session, job = queue_localization(db, settings=settings, video=video, user_id=user_id)
    return Accepted(video, job, session, created=True)


def queue_localization(
    db: Session, *, settings: Settings, video: Video, user_id: int | None
) -> tuple[CartSession, Job]:
    """Create (or reset) the video's session and queue a localize job for it."""
    sid = localized_session_id(video.sha256)
    session = db.get(CartSession, sid)
    start = video.recorded_at or video.uploaded_at
    if session is None:
        session = CartSession(id=sid, store_id=video.store_id, video_id=video.id, start_ts=start)
        db.add(session)
    session.source = "localized"
    session.status = SessionStatus.pending.value
    session.error = None
    active = db.execute(
        select(Job).where(Job.video_id == video.id, Job.state.in_(queue.ACTIVE))
    ).scalar_one_or_none()
    if active is not None:
        return session, active
    job = queue.enqueue(
        db,
        kind="localize",
        video_id=video.id,
        store_id=video.store_id,
        session_id=sid,
        created_by=user_id,
        max_attempts=settings.job_max_attempts,
    )
    return session, job


def video_path(settings: Settings, video: Video) -> Path | None:
    if video.storage_path is None:
        return None
    return settings.data_dir / video.storage_path


def accept_local_file(
    db: Session, *, settings: Settings, path: Path, store_id: str, recorded_at: datetime | None
) -> Accepted:
    """Register a video file from disk exactly as if it had been uploaded (demo, CLI)."""
    import hashlib
    import uuid

    settings.uploads_tmp_dir.mkdir(parents=True, exist_ok=True)
    tmp = settings.uploads_tmp_dir / f"{uuid.uuid4().hex}.part"
    h = hashlib.sha256()
    with open(path, "rb") as src, open(tmp, "wb") as dst:
        head = src.read(64)
        h.update(head)
        dst.write(head)
        for chunk in iter(lambda: src.read(1024 * 1024), b""):
            h.update(chunk)
            dst.write(chunk)
    upload = ReceivedUpload(
        filename=Path(path).name,
        temp_path=tmp,
        size=tmp.stat().st_size,
        sha256=h.hexdigest(),
        head=head,
    )
    return accept_upload(
        db,
        settings=settings,
        upload=upload,
        store_id=store_id,
        recorded_at=recorded_at,
        user_id=None,
    )
