"""A manager on another machine opens the 3D view through the API's own origin and sign-in."""

from __future__ import annotations

import pytest
from playwright.sync_api import Page, WebSocket

from tests.browser.conftest import csrf_headers
from tests.conftest import REPO

pytestmark = pytest.mark.browser


def test_the_3d_view_loads_through_the_api_origin(page: Page) -> None:
    sessions = page.request.get("/api/sessions?limit=5&source=simulated").json()
    sid = next(s["id"] for s in sessions if s.get("trajectory_path") or s["status"] != "pending")
    r = page.request.post(f"/api/sessions/{sid}/scene", headers=csrf_headers(page))
    assert r.ok, r.text()
    url = r.json()["url"]
    assert url.startswith(f"/api/sessions/{sid}/scene/")
    sockets: list[WebSocket] = []
    frames: list[int] = []
    page.on(
        "websocket",
        lambda ws: (sockets.append(ws), ws.on("framereceived", lambda f: frames.append(1))),
    )
    page.goto(url)
    page.wait_for_function("() => document.querySelector('canvas') !== null", timeout=30_000)
    page.wait_for_timeout(3000)
    assert sockets, "the viewer opened no websocket"
    # same origin as the page: reachable wherever the API is, behind its sign-in
    origin = page.url.split("/api/", 1)[0].replace("http", "ws", 1)
    assert sockets[0].url.startswith(f"{origin}/api/sessions/{sid}/scene"), sockets[0].url
    assert frames, "no scene data came through the relay"
    page.screenshot(path=str(REPO / "docs" / "images" / "screenshots" / "scene-3d.png"))
