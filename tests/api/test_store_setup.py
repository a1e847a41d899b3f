"""An admin sets up a store: creates it, uploads its floor plan at scale, draws its zones."""

from __future__ import annotations

import io

from fastapi.testclient import TestClient
from PIL import Image

from backend.api.main import create_app
from backend.core.settings import Settings
from tests.support.auth import login_admin


def _png(w: int, h: int) -> bytes:
    buf = io.BytesIO()
    Image.new("RGB", (w, h), (240, 240, 230)).save(buf, format="PNG")
    return buf.getvalue()


def test_create_store_upload_floorplan_and_zones(settings: Settings) -> None:
    with TestClient(create_app(settings)) as client:
        headers = login_admin(client, settings)
        r = client.post(
            "/api/stores",
            json={"slug": "north", "name": "North branch", "width_m": 40, "height_m": 20},
            headers=headers,
        )
        assert r.status_code == 201, r.text
        assert [z["name"] for z in r.json()["zones"]] == ["Whole store"]

        dup = client.post(
            "/api/stores",
            json={"slug": "north", "name": "x", "width_m": 1, "height_m": 1},
            headers=headers,
        )
        assert dup.status_code == 409

        r = client.put(
            "/api/stores/north/floorplan",
            files={"file": ("plan.png", _png(800, 400), "image/png")},
            data={"width_m": "40", "height_m": "20"},
            headers=headers,
        )
        assert r.status_code == 200, r.text
        store = r.json()
        assert store["floorplan_url"] == "/api/stores/north/floorplan.png"
        a = store["floorplan_pixel_to_metre"]
        # bottom-left pixel (0, 400) is the origin, top-right (800, 0) is (40 m, 20 m)
        assert (a[0][0] * 0 + a[0][2], a[1][1] * 400 + a[1][2]) == (0.0, 0.0)
        assert (a[0][0] * 800 + a[0][2], a[1][1] * 0 + a[1][2]) == (40.0, 20.0)
        img = client.get("/api/stores/north/floorplan.png")
        assert img.status_code == 200 and Image.open(io.BytesIO(img.content)).size == (800, 400)

        bad = client.put(
            "/api/stores/north/floorplan",
            files={"file": ("plan.png", b"not an image", "image/png")},
            headers=headers,
        )
        assert bad.status_code == 422 and "PNG or JPEG" in bad.json()["detail"]

        zones = [
            {
                "zone_index": 0,
                "name": "Produce",
                "department": "produce",
                "color": "#228833",
                "polygon": [[0, 0], [20, 0], [20, 20], [0, 20]],
            },
            {
                "zone_index": 1,
                "name": "Dairy",
                "department": "dairy",
                "color": "#4477aa",
                "polygon": [[20, 0], [40, 0], [40, 20], [20, 20]],
            },
        ]

        def outlined() -> list[str]:
            fig = client.get(
                "/api/analytics/heatmap",
                params={"store_id": "north", "format": "figure"},
                headers=headers,
            )
            assert fig.status_code == 200, fig.text
            return [t["name"] for t in fig.json()["data"] if t.get("mode") == "lines"]

        assert outlined() == ["Whole store"]  # the geometry is now cached in the API
        r = client.put("/api/stores/north/zones", json=zones, headers=headers)
        assert r.status_code == 200, r.text
        assert outlined() == ["Produce", "Dairy"], "the dashboard kept the old zones"
        assert [(z["zone_index"], z["department"]) for z in r.json()["zones"]] == [
            (0, "produce"),
            (1, "dairy"),
        ]

        gap = [dict(zones[0]), dict(zones[1], zone_index=5)]
        r = client.put("/api/stores/north/zones", json=gap, headers=headers)
        assert r.status_code == 422 and "0..n-1" in r.text
        assert len(client.get("/api/stores/north", headers=headers).json()["zones"]) == 2
