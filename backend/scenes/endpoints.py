"""Open a session's 3D scene (a viser server started on demand)."""

from __future__ import annotations

import asyncio
import contextlib
from urllib.parse import quote

import httpx
import websockets.exceptions
from fastapi import APIRouter, HTTPException, Request, Response, WebSocket
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel, Field
from websockets.asyncio.client import connect as ws_connect
from websockets.typing import Subprotocol

from backend.api.deps import DbSession, SettingsDep
from backend.scenes.service import SceneError, SceneManager
from backend.sessions.models import CartSession
from backend.stores.service import store_dir

router = APIRouter(prefix="/api/sessions", tags=["scenes"])


class SceneOut(BaseModel):
    url: str = Field(description="the viewer through the API's own origin (same sign-in)")
    port: int = Field(description="the viewer's local port (reached only through the API)")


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
    # served through this origin (proxy below): reachable wherever the API is, with its sign-in
    return SceneOut(url=f"/api/sessions/{quote(session_id, safe='')}/scene/", port=port)


# Headers of the viewer's answers that the browser needs; hop-by-hop ones stay behind.
PASSED_HEADERS = ("content-type", "cache-control", "last-modified", "etag")


def _port(manager: SceneManager, session_id: str) -> int:
    port = manager.port_of(session_id)
    if port is None:
        raise HTTPException(404, "this session's 3D view is not open (or closed when idle)")
    return port


@router.get("/{session_id}/scene/{path:path}", include_in_schema=False)
async def scene_http(session_id: str, path: str, request: Request) -> Response:
    """The viewer's page and files, proxied from its local port (role-checked like the session)."""
    port = _port(request.app.state.scenes, session_id)
    async with httpx.AsyncClient(timeout=30.0) as client:
        try:
            r = await client.get(
                f"http://127.0.0.1:{port}/{path}",
                params=request.query_params,
                # plain bytes from the viewer (it may label an uncompressed file as gzip)
                headers={"accept-encoding": "identity"},
            )
        except httpx.HTTPError as exc:
            raise HTTPException(502, f"the 3D viewer did not answer: {exc}") from exc
    headers = {k: v for k, v in r.headers.items() if k.lower() in PASSED_HEADERS}
    return Response(r.content, status_code=r.status_code, headers=headers)


@router.websocket("/{session_id}/scene")
async def scene_ws_root(websocket: WebSocket, session_id: str) -> None:
    """The viewer's websocket where its page opens it (the page's path, trailing / dropped)."""
    await scene_ws(websocket, session_id, "")


@router.websocket("/{session_id}/scene/{path:path}")
async def scene_ws(websocket: WebSocket, session_id: str, path: str) -> None:
    """The viewer's websocket, relayed both ways (the router's dependency checked the role)."""
    port = _port(websocket.app.state.scenes, session_id)
    subprotocols = [Subprotocol(p) for p in websocket.scope.get("subprotocols", [])]
    try:
        upstream = await ws_connect(
            f"ws://127.0.0.1:{port}/", subprotocols=subprotocols or None, max_size=None
        )
    except (OSError, websockets.exceptions.WebSocketException):
        await websocket.close(1011, "the 3D viewer did not answer")
        return
    await websocket.accept(subprotocol=upstream.subprotocol)

    async def down() -> None:
        async for msg in upstream:
            if isinstance(msg, bytes):
                await websocket.send_bytes(msg)
            else:
                await websocket.send_text(msg)

    async def up() -> None:
        while True:
            msg = await websocket.receive()
            if msg["type"] == "websocket.disconnect":
                return
            if msg.get("bytes") is not None:
                await upstream.send(msg["bytes"])
            elif msg.get("text") is not None:
                await upstream.send(msg["text"])

    tasks = [asyncio.create_task(down()), asyncio.create_task(up())]
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for t in tasks:
            t.cancel()
        await upstream.close()
        with contextlib.suppress(RuntimeError):  # already closed by the browser
            await websocket.close()
