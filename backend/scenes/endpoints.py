"""Open a session's 3D scene (a viser server started on demand)."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Request
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel

from backend.api.deps import DbSession, SettingsDep
from backend.scenes.service import SceneError, SceneManager
from backend.sessions.models import CartSession
from backend.stores.service import store_dir

router = APIRouter(prefix="/api/sessions", tags=["scenes"])


class SceneOut(BaseModel):
    url: str
    port: int


@router.post("/{session_id}/scene", response_model=SceneOut)
async def open_scene(
    session_id: str, request: Request, db: DbSession, settings: SettingsDep
) -> SceneOut:
    """Start (or reuse) the session's 3D viewer: shelves, zones, trajectory, camera frustums."""
    s = db.get(CartSession, session_id)
    if s is None:
        raise HTTPException(404, f"no session {session_id!r}")
    if not s.trajectory_path:
        raise HTTPException(409, f"session {session_id!r} has no trajectory yet ({s.status})")
    trajectory = settings.data_dir / s.trajectory_path
    store_json = store_dir(settings.stores_dir, s.store_id) / "store.json"
    if not trajectory.is_file() or not store_json.is_file():
        raise HTTPException(409, "the session's trajectory or store files are missing")
    manager: SceneManager = request.app.state.scenes
    try:
        port = await run_in_threadpool(
            manager.ensure,
            session_id,
            store_json=store_json,
            trajectory=trajectory,
            frames_dir=settings.frames_dir / session_id,
        )
    except SceneError as exc:
        raise HTTPException(503, str(exc)) from exc
    host = request.url.hostname or "127.0.0.1"
    return SceneOut(url=f"http://{host}:{port}/", port=port)
