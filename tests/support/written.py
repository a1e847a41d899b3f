"""A session the worker has written (Parquet file + `written` row), for tests of what follows."""

from __future__ import annotations

import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
from fastapi.testclient import TestClient

from backend.core.settings import Settings
from backend.db.session import session_scope
from backend.domain.quality import UNLOCALIZED_SIGMA_M
from backend.domain.trajectory import POINT_SCHEMA, write_parquet_atomic
from backend.sessions.models import CartSession, SessionStatus

START = datetime(2026, 3, 2, 9, 0, tzinfo=UTC)


def write_session(
    settings: Settings,
    sid: str,
    store_id: str,
    n: int,
    *,
    source: str = "localized",
    unlocalized: int = 0,
    sigma_m: float = 0.4,
    confidence: float = 0.9,
    model_version_id: int | None = None,
) -> Path:
    """A straight walk of n frames at 3 fps from x = 1 to 9 m (zone 0, then zone 1 from x = 5),
    whose last `unlocalized` frames were not placed; returns the Parquet file's path."""
    t = np.arange(n) / 3.0
    zone = (np.linspace(1, 9, n) >= 5).astype(np.int16)
    sigma = np.full(n, sigma_m, np.float32)
    conf = np.full(n, confidence, np.float32)
    if unlocalized:
        zone[n - unlocalized :] = -1
        sigma[n - unlocalized :] = UNLOCALIZED_SIGMA_M
        conf[n - unlocalized :] = 0.0
    table = pa.table(
        {
            "session_id": [sid] * n,
            "store_id": [store_id] * n,
            "frame_index": np.arange(n, dtype=np.int32),
            "t": t,
            "ts": pa.array([START.timestamp() * 1e6 + s * 1e6 for s in t], pa.int64()).cast(
                pa.timestamp("us", tz="UTC")
            ),
            "x": np.linspace(1, 9, n, dtype=np.float32),
            "y": np.full(n, 4, np.float32),
            "u": np.ones(n, np.float32),
            "v": np.zeros(n, np.float32),
            "heading_deg": np.zeros(n, np.float32),
            "zone_id": zone,
            "zone_confidence": conf,
            "position_sigma_m": sigma,
            "source": [source] * n,
        }
    ).cast(POINT_SCHEMA)
    path = write_parquet_atomic(table, settings.trajectories_dir / f"{sid}.parquet")
    with session_scope(settings.sqlalchemy_url) as db:
        db.add(
            CartSession(
                id=sid,
                store_id=store_id,
                source=source,
                status=SessionStatus.written.value,
                start_ts=START,
                duration_s=float(t[-1]),
                frames=n,
                trajectory_path=str(path.relative_to(settings.data_dir)),
                model_version_id=model_version_id,
            )
        )
    return path


def wait_status(client: TestClient, sid: str, headers: dict[str, str]) -> dict[str, Any]:
    """The session once the API has judged it (no longer `written`), or as it is after 30 s."""
    deadline = time.monotonic() + 30
    while True:
        s = client.get(f"/api/sessions/{sid}", headers=headers).json()
        if s["status"] != "written" or time.monotonic() > deadline:
            return s  # type: ignore[no-any-return]
        time.sleep(0.1)
