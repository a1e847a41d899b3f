"""From a session page, a manager opens the 3D scene of the store and the trajectory."""

from __future__ import annotations

from datetime import UTC, datetime

import numpy as np
import pyarrow as pa
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from backend.api.main import create_app
from backend.core.settings import Settings
from backend.db.session import session_scope
from backend.domain.spec import StoreSpec
from backend.domain.trajectory import POINT_SCHEMA, write_parquet_atomic
from backend.sessions.models import CartSession
from backend.stores.service import upsert_store
from tests.api.test_upload_flow import STORE
from tests.support.auth import login_admin
from worker.scene.viewer import _yaw_wxyz


def _trajectory(settings: Settings, sid: str, n: int = 40) -> str:
    t = np.arange(n) / 3.0
    table = pa.table(
        {
            "session_id": [sid] * n,
            "store_id": ["corner"] * n,
            "frame_index": np.arange(n, dtype=np.int32),
            "t": t,
            "ts": pa.array(((1_764_000_000 + t) * 1e6).astype(np.int64)).cast(
                pa.timestamp("us", tz="UTC")
            ),
            "x": np.linspace(1, 9, n).astype(np.float32),
            "y": np.full(n, 4.0, np.float32),
            "u": np.ones(n, np.float32),
            "v": np.zeros(n, np.float32),
            "heading_deg": np.zeros(n, np.float32),
            "zone_id": (np.linspace(1, 9, n) > 5).astype(np.int16),
            "zone_confidence": np.ones(n, np.float32),
            "position_sigma_m": np.full(n, 0.2, np.float32),
            "source": ["ground_truth"] * n,
        },
        schema=POINT_SCHEMA,
    )
    path = write_parquet_atomic(table, settings.trajectories_dir / f"{sid}.parquet")
    return str(path.relative_to(settings.data_dir))


def test_open_the_3d_scene_of_a_session(settings: Settings) -> None:
    with session_scope(settings.sqlalchemy_url) as db:
        upsert_store(
            db,
            spec=StoreSpec.model_validate(STORE),
            stores_root=settings.stores_dir,
            source_dir=None,
        )
        db.add(
            CartSession(
                id="gt-1",
                store_id="corner",
                source="ground_truth",
                status="written",
                start_ts=datetime(2026, 12, 1, 9, tzinfo=UTC),
                trajectory_path=_trajectory(settings, "gt-1"),
            )
        )
        db.add(
            CartSession(
                id="pending-1", store_id="corner", start_ts=datetime(2026, 12, 1, 9, tzinfo=UTC)
            )
        )
    with TestClient(create_app(settings)) as client:
        headers = login_admin(client, settings)
        r = client.post("/api/sessions/gt-1/scene", headers=headers)
        assert r.status_code == 200, r.text
        url = r.json()["url"]
        # the viewer through the API's own origin and sign-in, never a port of its own
        assert url == "/api/sessions/gt-1/scene/"
        page = client.get(url, headers=headers)
        assert page.status_code == 200 and "<html" in page.text.lower()
        import viser

        proto = f"viser-v{viser.__version__}"
        with client.websocket_connect(url, subprotocols=[proto]) as ws:
            assert ws.accepted_subprotocol == proto
            first = ws.receive_bytes()  # the scene's messages arrive through the relay
            assert len(first) > 0
        # signed out, neither the page nor the websocket opens
        client.cookies.clear()
        assert client.get(url).status_code == 401
        try:
            with client.websocket_connect(url, subprotocols=[proto]):
                raise AssertionError("an anonymous websocket was accepted")
        except WebSocketDisconnect:
            pass
        headers = login_admin(client, settings)
        again = client.post("/api/sessions/gt-1/scene", headers=headers)
        assert again.json()["port"] == r.json()["port"], "a running scene is reused"
        assert client.post("/api/sessions/pending-1/scene", headers=headers).status_code == 409
        assert client.post("/api/sessions/nope/scene", headers=headers).status_code == 404


def test_camera_orientation_points_along_the_heading() -> None:
    for u, v in [(1.0, 0.0), (0.0, 1.0), (-0.6, 0.8)]:
        w, x, y, z = _yaw_wxyz(u, v)
        q = np.array([w, x, y, z])
        assert np.isclose(np.linalg.norm(q), 1.0)
        # rotate the camera's forward axis (+z) by q
        vec = np.array([0.0, 0.0, 1.0])
        qv = np.array([x, y, z])
        rotated = vec + 2 * np.cross(qv, np.cross(qv, vec) + w * vec)
        assert np.allclose(rotated, [u, v, 0.0], atol=1e-6)


def test_the_3d_view_opens_framing_the_whole_store() -> None:
    """The camera starts where every corner of the floor is in view, not a metre from a frustum."""
    import math

    from worker.scene.viewer import framing_camera

    for w, h in ((10.0, 8.0), (60.0, 25.0), (12.0, 40.0)):
        (px, py, pz), target = framing_camera(w, h)
        assert target == (w / 2, h / 2, 0.0)
        eye = np.array([px, py, pz])
        forward = np.array(target) - eye
        forward /= np.linalg.norm(forward)
        for corner in ((0, 0, 0), (w, 0, 0), (0, h, 0), (w, h, 0)):
            ray = np.array(corner, float) - eye
            angle = math.degrees(math.acos(float(ray @ forward / np.linalg.norm(ray))))
            assert angle < 75.0 / 2, (w, h, corner, angle)
