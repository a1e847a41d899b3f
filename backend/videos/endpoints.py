"""Video routes: streamed upload (deduplicated by sha256), list, detail."""

from __future__ import annotations

from datetime import UTC, datetime

from fastapi import APIRouter, HTTPException, Query, Request, Response
from sqlalchemy import select

from backend.api.deps import DbSession, SettingsDep
from backend.api.security import owner_scope
from backend.jobs.endpoints import job_views
from backend.videos import service
from backend.videos.models import Video
from backend.videos.schemas import UploadOut, VideoOut
from backend.videos.upload import UploadError, discard, receive_multipart

router = APIRouter(prefix="/api/videos", tags=["videos"])

UPLOAD_BODY = {
    "requestBody": {
        "required": True,
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["file", "store_id"],
                    "properties": {
                        "file": {"type": "string", "format": "binary"},
                        "store_id": {"type": "string"},
                        "recorded_at": {"type": "string", "format": "date-time"},
                    },
                }
            }
        },
    }
}


def _parse_time(value: str | None) -> datetime | None:
    if not value:
        return None
    try:
        ts = datetime.fromisoformat(value.replace("Z", "+00:00"))
    except ValueError as exc:
        raise UploadError(f"recorded_at {value!r} is not an ISO 8601 date-time", 422) from exc
    return ts.replace(tzinfo=UTC) if ts.tzinfo is None else ts.astimezone(UTC)


@router.post(
    "",
    response_model=UploadOut,
    status_code=201,
    openapi_extra=UPLOAD_BODY,
    responses={200: {"model": UploadOut, "description": "the same bytes were uploaded before"}},
)
async def upload_video(
    request: Request, response: Response, db: DbSession, settings: SettingsDep
) -> UploadOut:
    """Upload a video (multipart: file, store_id, optional recorded_at); queues its localization."""
    declared = request.headers.get("content-length")
    if declared and declared.isdigit() and int(declared) > settings.upload_max_bytes + 1024 * 1024:
        raise HTTPException(
            413, f"the file is larger than the upload limit of {settings.upload_max_bytes} bytes"
        )
    try:
        upload = await receive_multipart(
            request.headers.get("content-type", ""),
            request.stream(),
            tmp_dir=settings.uploads_tmp_dir,
            max_bytes=settings.upload_max_bytes,
        )
    except UploadError as exc:
        raise HTTPException(exc.status, str(exc)) from exc
    try:
        store_id = upload.fields.get("store_id", "").strip()
        if not store_id:
            raise UploadError("store_id is required", 422)
        accepted = service.accept_upload(
            db,
            settings=settings,
            upload=upload,
            store_id=store_id,
            recorded_at=_parse_time(upload.fields.get("recorded_at")),
            user_id=getattr(request.state, "user_id", None),
        )
    except UploadError as exc:
        discard(upload)
        raise HTTPException(exc.status, str(exc)) from exc
    note = None
    if not accepted.created:
        response.status_code = 200
        v = accepted.video
        when = v.uploaded_at.strftime("%Y-%m-%d %H:%M UTC")
        note = f"This file ({v.original_name}) was already uploaded on {when}"
        if v.store_id != store_id:
            note += (
                f" for store {v.store_id!r}: one recording belongs to one store, so it stays"
                f" with {v.store_id!r} and nothing was added to {store_id!r}."
            )
        else:
            note += ": its session is shown instead of processing it twice."
    return UploadOut(
        video=VideoOut.model_validate(accepted.video),
        job=job_views(db, [accepted.job], settings)[0] if accepted.job else None,
        session_id=accepted.session.id if accepted.session else None,
        created=accepted.created,
        note=note,
    )


@router.get("", response_model=list[VideoOut])
def list_videos(
    request: Request,
    db: DbSession,
    store_id: str | None = Query(None, max_length=64),
    limit: int = Query(100, ge=1, le=1000),
) -> list[Video]:
    """Uploaded videos, newest first."""
    q = select(Video).order_by(Video.uploaded_at.desc()).limit(limit)
    if store_id:
        q = q.where(Video.store_id == store_id)
    if (owner := owner_scope(request)) is not None:
        q = q.where(Video.uploaded_by == owner)
    return list(db.execute(q).scalars())


@router.get("/{video_id}", response_model=VideoOut)
def get_video(video_id: str, db: DbSession) -> Video:
    """One video's metadata."""
    video = db.get(Video, video_id)
    if video is None:
        raise HTTPException(404, f"no video {video_id!r}")
    return video
