"""Session routes: list, detail, trajectory as JSON and CSV."""

from __future__ import annotations

import json
import re
from pathlib import Path

from fastapi import APIRouter, HTTPException, Query, Request
from fastapi.responses import FileResponse, StreamingResponse
from pydantic import BaseModel

from backend.api.deps import Analytics, CurrentUser, DbSession, SettingsDep
from backend.api.security import owner_scope
from backend.sessions import service
from backend.sessions.models import CartSession, SessionStatus
from backend.sessions.schemas import SessionOut, TrajectoryOut
from backend.sessions.trajectory import (
    trajectory_columns,
    trajectory_columns_from_file,
    trajectory_csv,
)

router = APIRouter(prefix="/api/sessions", tags=["sessions"])
SESSION_ID = re.compile(r"[A-Za-z0-9_-]{1,64}")


@router.get("", response_model=list[SessionOut])
def list_sessions(
    request: Request,
    db: DbSession,
    store_id: str | None = Query(None, max_length=64),
    status: str | None = Query(None, max_length=16),
    source: str | None = Query(None, max_length=16),
    limit: int = Query(200, ge=1, le=5000),
    offset: int = Query(0, ge=0, le=2**62),
) -> list[CartSession]:
    """Sessions newest first."""
    return service.list_sessions(
        db,
        store_id=store_id,
        status=status,
        source=source,
        limit=limit,
        offset=offset,
        uploaded_by=owner_scope(request),
    )


def _ready(db: DbSession, session_id: str) -> CartSession:
    s = db.get(CartSession, session_id)
    if s is None:
        raise HTTPException(404, f"no session {session_id!r}")
    if s.status != SessionStatus.ready.value:
        raise HTTPException(
            409, f"session {session_id!r} is {s.status}, its trajectory is not ready"
        )
    return s


@router.get("/{session_id}", response_model=SessionOut)
def get_session(session_id: str, db: DbSession) -> CartSession:
    """One session's metadata and summary."""
    s = db.get(CartSession, session_id)
    if s is None:
        raise HTTPException(404, f"no session {session_id!r}")
    return s


@router.post("/{session_id}/include", response_model=SessionOut)
def include_session(
    session_id: str, db: DbSession, user: CurrentUser, analytics: Analytics, settings: SettingsDep
) -> CartSession:
    """Include a session that needs review in analytics (administrators): its frames did not
    look like the store, and an administrator has checked that it is the right store."""
    try:
        return service.include_session(
            db,
            analytics,
            session_id,
            data_dir=settings.data_dir,
            by=user.username,
        )
    except LookupError as exc:
        raise HTTPException(404, str(exc)) from exc
    except service.NotReviewable as exc:
        raise HTTPException(409, str(exc)) from exc
    except FileNotFoundError as exc:
        raise HTTPException(409, str(exc)) from exc


@router.get("/{session_id}/trajectory", response_model=TrajectoryOut)
def get_trajectory(
    session_id: str, db: DbSession, analytics: Analytics, settings: SettingsDep
) -> TrajectoryOut:
    """The session's localized points (x, y in metres, heading, zone, uncertainty). A session
    held for review is read from its file, so it can be checked before it is included; it
    stays out of analytics and exports."""
    s = db.get(CartSession, session_id)
    if s is not None and s.status == SessionStatus.needs_review.value and s.trajectory_path:
        path = settings.data_dir / s.trajectory_path
        if not path.is_file():
            raise HTTPException(409, "the trajectory file of this session is missing")
        cols = trajectory_columns_from_file(analytics, path, session_id)
    else:
        s = _ready(db, session_id)
        cols = trajectory_columns(analytics, session_id)
    if cols is None:
        raise HTTPException(409, f"session {session_id!r} has no points in analytics")
    return TrajectoryOut(
        session_id=session_id,
        n=len(cols["t"]),
        source=s.source,
        **{k: v for k, v in cols.items() if k not in ("session_id", "store_id", "source")},
    )


@router.get("/{session_id}/trajectory.csv", response_class=StreamingResponse)
def get_trajectory_csv(session_id: str, db: DbSession, analytics: Analytics) -> StreamingResponse:
    """The session's points as CSV (header row, ISO timestamps)."""
    _ready(db, session_id)
    return StreamingResponse(
        trajectory_csv(analytics, session_id),
        media_type="text/csv; charset=utf-8",
        headers={"Content-Disposition": f'attachment; filename="{session_id}.csv"'},
    )


class FrameOut(BaseModel):
    frame_index: int
    t: float
    url: str


def _frames_dir(settings: SettingsDep, session_id: str) -> Path:
    if not SESSION_ID.fullmatch(session_id):
        raise HTTPException(404, "no such session")
    return settings.frames_dir / session_id


@router.get("/{session_id}/frames", response_model=list[FrameOut])
def list_frames(session_id: str, db: DbSession, settings: SettingsDep) -> list[FrameOut]:
    """The session's playback frames (sampled, faces blurred), in time order."""
    if db.get(CartSession, session_id) is None:
        raise HTTPException(404, f"no session {session_id!r}")
    index = _frames_dir(settings, session_id) / "index.json"
    if not index.is_file():
        return []
    return [
        FrameOut(
            frame_index=f["frame_index"],
            t=f["t"],
            url=f"/api/sessions/{session_id}/frames/{f['frame_index']}.jpg",
        )
        for f in json.loads(index.read_text())
    ]


@router.get("/{session_id}/frames/{frame_index}.jpg", response_class=FileResponse)
def get_frame(session_id: str, frame_index: int, settings: SettingsDep) -> FileResponse:
    """One playback frame as JPEG (faces blurred)."""
    path = _frames_dir(settings, session_id) / f"{frame_index:07d}.jpg"
    if frame_index < 0 or not path.is_file():
        raise HTTPException(404, "no such frame")
    return FileResponse(path, media_type="image/jpeg", headers={"Cache-Control": "max-age=3600"})
