"""Session routes: list, detail, trajectory as JSON and CSV."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Query
from fastapi.responses import StreamingResponse

from backend.api.deps import Analytics, DbSession
from backend.sessions import service
from backend.sessions.models import CartSession, SessionStatus
from backend.sessions.schemas import SessionOut, TrajectoryOut
from backend.sessions.trajectory import trajectory_columns, trajectory_csv

router = APIRouter(prefix="/api/sessions", tags=["sessions"])


@router.get("", response_model=list[SessionOut])
def list_sessions(
    db: DbSession,
    store_id: str | None = Query(None, max_length=64),
    status: str | None = Query(None, max_length=16),
    source: str | None = Query(None, max_length=16),
    limit: int = Query(200, ge=1, le=5000),
    offset: int = Query(0, ge=0),
) -> list[CartSession]:
    """Sessions newest first."""
    return service.list_sessions(
        db, store_id=store_id, status=status, source=source, limit=limit, offset=offset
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


@router.get("/{session_id}/trajectory", response_model=TrajectoryOut)
def get_trajectory(session_id: str, db: DbSession, analytics: Analytics) -> TrajectoryOut:
    """The session's localized points (x, y in metres, heading, zone, uncertainty)."""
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
