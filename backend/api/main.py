"""The FastAPI application: routers, the DuckDB owner, the ingest loop, the built frontend."""

from __future__ import annotations

import importlib
import logging
import threading
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import APIRouter, Depends, FastAPI
from fastapi.responses import FileResponse, HTMLResponse
from fastapi.staticfiles import StaticFiles

from backend.analytics.db import AnalyticsDB
from backend.api.security import authorize
from backend.core.faults import crash_point
from backend.core.memory import fix_malloc_thresholds
from backend.core.settings import REPO_ROOT, Settings, get_settings
from backend.scenes.service import SceneManager
from backend.sessions.service import ingest_written_sessions
from backend.videos.retention import sweep_raw_videos

log = logging.getLogger("egocart.api")
FRONTEND_DIST = REPO_ROOT / "frontend" / "dist"

ROUTERS = [
    "backend.api.health",
    "backend.accounts.endpoints",
    "backend.stores.endpoints",
    "backend.videos.endpoints",
    "backend.mapping.endpoints",
    "backend.modelversions.endpoints",
    "backend.jobs.endpoints",
    "backend.sessions.endpoints",
    "backend.scenes.endpoints",
    "backend.analytics.endpoints",
]

MINIMAL_PAGE = """<!doctype html><html lang="en"><head><meta charset="utf-8">
<title>EgoCart Analytics</title></head><body><main><h1>EgoCart Analytics</h1>
<p>The API is running. The web app is not built yet: run <code>make frontend</code>.</p>
<p><a href="/api/docs">API documentation</a></p></main></body></html>"""


class IngestLoop:
    """Background thread: load finished trajectories into DuckDB (this process owns it)."""

    def __init__(self, settings: Settings, analytics: AnalyticsDB) -> None:
        self.settings, self.analytics = settings, analytics
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._thread = threading.Thread(target=self._run, name="ingest", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def wake(self) -> None:
        self._wake.set()

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        self._thread.join(timeout=10)

    def run_once(self) -> int:
        n = ingest_written_sessions(
            self.settings.sqlalchemy_url, self.analytics, data_dir=self.settings.data_dir
        )
        sweep_raw_videos(self.settings)
        return n

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self.run_once()
            except Exception:
                log.exception("ingest pass failed")
            self._wake.wait(self.settings.ingest_poll_seconds)
            self._wake.clear()


def create_app(settings: Settings | None = None) -> FastAPI:
    """Build the app; settings default to the environment's."""
    settings = settings or get_settings()
    settings.check_production()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        fix_malloc_thresholds()  # flat memory under uploads (backend/core/memory.py)
        settings.ensure_dirs()
        _discard_interrupted_uploads(settings)
        analytics = AnalyticsDB(
            settings.duckdb_path, recycle_after=settings.analytics_recycle_queries
        )
        if settings.fault_at == "ingest":
            analytics.ingest_hooks = (lambda _cur, _sid: crash_point("ingest", "ingest"),)
        app.state.analytics = analytics
        loop = IngestLoop(settings, analytics)
        app.state.ingest = loop
        loop.start()
        app.state.scenes = SceneManager(bind_host=settings.scene_bind_host)
        try:
            yield
        finally:
            app.state.scenes.stop_all()
            loop.stop()
            analytics.close()

    app = FastAPI(
        title="EgoCart Analytics",
        version="0.1.0",
        openapi_url="/api/openapi.json",
        docs_url="/api/docs",
        redoc_url=None,
        lifespan=lifespan,
    )
    app.state.settings = settings
    for module in ROUTERS:
        try:
            router: APIRouter = importlib.import_module(module).router
        except ModuleNotFoundError as exc:
            if exc.name != module:
                raise
            continue
        # One policy table decides every API route (backend/api/security.py).
        app.include_router(router, dependencies=[Depends(authorize)])
    _mount_frontend(app, FRONTEND_DIST)
    return app


def _discard_interrupted_uploads(settings: Settings) -> None:
    """Uploads cut off by a crash leave temp files; this process is their only writer."""
    for part in settings.uploads_tmp_dir.glob("*.part"):
        log.info("removing interrupted upload %s", part.name)
        part.unlink(missing_ok=True)


def _mount_frontend(app: FastAPI, dist: Path) -> None:
    index = dist / "index.html"
    if (dist / "assets").is_dir():
        app.mount("/assets", StaticFiles(directory=dist / "assets"), name="assets")

    @app.get("/{path:path}", include_in_schema=False, response_model=None)
    def spa(path: str) -> FileResponse | HTMLResponse:
        if path.startswith("api/"):
            return HTMLResponse("not found", status_code=404)
        candidate = (dist / path).resolve()
        if path and candidate.is_file() and dist.resolve() in candidate.parents:
            return FileResponse(candidate)
        if index.is_file():
            return FileResponse(index)
        return HTMLResponse(MINIMAL_PAGE)
