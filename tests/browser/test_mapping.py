"""The admin checks a store's mapping on its onboarding page: the pieces over the plan with their
scores, a piece turned and dragged onto a shelf (its score follows), and the store's model
versions with the one in use switched.

The piece is made without Structure from Motion, to keep the story short: a drive from the
entrance of the stack's store, seen in a turned frame of its own as SfM + depth scale give it, its
depth scans rendered, and placed by the worker's own search (`worker.mapping.placement.search`).
`tests/mapping/test_map_video.py` runs the whole `map` job on a rendered video."""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from playwright.sync_api import Page, expect
from sqlalchemy import delete

from backend.db.session import session_scope
from backend.mapping.models import MappingState, MappingVideo
from backend.mapping.service import placement_file
from backend.modelversions.models import ModelVersion
from backend.modelversions.service import (
    activate_model_version,
    get_active_model_version,
    register_model_version,
)
from backend.stores.service import get_store_spec
from tests.browser.conftest import screenshot
from tests.browser.stack import STORE_ID, Stack

pytestmark = pytest.mark.browser


def _mapped_piece(stack: Stack) -> dict[str, Any]:
    from backend.domain.placement import placement_json
    from backend.domain.planfit import scan_json
    from backend.domain.zones import points_in_polygon
    from worker.mapping.camera import Intrinsics
    from worker.mapping.placement import PlanGrids, accepted, scan_points, search
    from worker.sim.paths import Planner, Track, drive_waypoints
    from worker.sim.render import Renderer

    with session_scope(stack.settings.sqlalchemy_url, writes=False) as db:
        spec = get_store_spec(db, STORE_ID)
    assert spec.entrance is not None
    # a free point about 4 m from the entrance, away from every obstacle
    gx, gy = np.meshgrid(np.arange(0.5, spec.width_m, 0.25), np.arange(0.5, spec.height_m, 0.25))
    gx, gy = gx.ravel(), gy.ravel()
    free = np.ones(len(gx), bool)
    for ob in spec.obstacles:
        for ox in (-0.6, 0.0, 0.6):
            for oy in (-0.6, 0.0, 0.6):
                free &= ~points_in_polygon(gx + ox, gy + oy, ob.polygon)
    d = np.hypot(gx - spec.entrance[0], gy - spec.entrance[1])
    k = int(np.argmin(np.where(free, np.abs(d - 4.0), np.inf)))
    track = Track()
    track.start(spec.entrance, np.pi / 2)
    drive_waypoints(Planner(spec), track, [(float(gx[k]), float(gy[k]))], 0.8)
    smp = track.sample(np.arange(0.05, track.duration, 0.4))
    truth = np.c_[smp["x"], smp["y"]]
    uv = np.c_[smp["u"], smp["v"]]
    th = 1.3  # the piece's own frame is turned and shifted, as SfM leaves it
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    lxy, luv = (truth - truth[0]) @ R.T + [2.0, -1.0], uv @ R.T
    cam = Intrinsics(height_m=spec.camera_height_m)
    rend = Renderer(spec, cam.width, cam.height)
    depths = [rend.render(x, y, u, v)[1] for (x, y), (u, v) in zip(truth, uv, strict=True)]
    scan = scan_points(lxy, luv, depths, cam)
    pl = search(PlanGrids.for_spec(spec, cam.height_m), lxy, scan, spec.entrance, 0.6, "entrance")
    frames = np.round(np.arange(0.05, track.duration, 0.4) * 10).astype(int).tolist()[: len(lxy)]
    ok = accepted(pl)
    return {
        "id": "walk.0",
        "run_id": "walk",
        "frames": frames,
        "span_s": [round(frames[0] / 10, 2), round(frames[-1] / 10, 2)],
        "xy": np.round(lxy, 4).tolist(),
        "uv": np.round(luv, 5).tolist(),
        "scale": 1.0,
        "checks": {},
        "scan": scan_json(scan),
        "candidate": placement_json(pl),
        "placement": placement_json(pl) if ok else None,
        "status": "placed" if ok else "needs points",
    }


def _add_mapped_video(stack: Stack, name: str, sha: str, placed: int) -> tuple[str, Path]:
    """A mapped video row of the stack's store with one piece; (its id, its placement file to
    write, its folder made)."""
    with session_scope(stack.settings.sqlalchemy_url) as db:
        mv = MappingVideo(
            store_id=STORE_ID,
            sha256=sha * 64,
            size_bytes=1,
            original_name=name,
            storage_path=f"mapping/{STORE_ID}/{name}",
            state=MappingState.mapped.value,
            summary={"pieces": 1, "placed": placed},
        )
        db.add(mv)
        db.flush()
        mv_id = mv.id
        f = placement_file(stack.settings, mv)
    f.parent.mkdir(parents=True, exist_ok=True)
    return mv_id, f


@pytest.fixture
def mapped(stack: Stack, model_dir: Path | None, tmp_path: Path) -> Iterator[dict[str, Any]]:
    """A mapped video with one piece, and two model versions (the second not active)."""
    url = stack.settings.sqlalchemy_url
    piece = _mapped_piece(stack)
    mv_id, f = _add_mapped_video(stack, "walk.mp4", "b", int(piece["status"] == "placed"))
    f.write_text(json.dumps({"version": 1, "runs": [], "pieces": [piece], "unplaced_spans": []}))
    with session_scope(url, writes=False) as db:
        before = get_active_model_version(db, store_id=STORE_ID)
        before_version = before.version if before else None
    yield {"piece": piece, "before": before_version, "model_dir": model_dir, "tmp": tmp_path}
    with session_scope(url) as db:
        db.execute(delete(MappingVideo).where(MappingVideo.id == mv_id))
        db.execute(delete(ModelVersion).where(ModelVersion.version.like("browser-%")))
        if before_version is not None:
            mv_before = db.query(ModelVersion).filter_by(version=before_version).one()
            activate_model_version(db, model_version=mv_before)
    f.unlink(missing_ok=True)


def _screen(
    box: dict[str, float], store: dict[str, Any], x: float, y: float
) -> tuple[float, float]:
    return (
        box["x"] + x / store["width_m"] * box["width"],
        box["y"] + (store["height_m"] - y) / store["height_m"] * box["height"],
    )


def test_admin_turns_and_drags_a_piece_and_switches_the_model(
    page: Page, stack: Stack, mapped: dict[str, Any]
) -> None:
    url = stack.settings.sqlalchemy_url
    piece_id = mapped["piece"]["id"]
    if mapped["before"] is None:
        # without a trained model the page says what that means before any version exists
        page.goto(f"/stores/{STORE_ID}/mapping")
        expect(page.get_by_test_id("no-active-model")).to_contain_text(
            "uploads for this store are refused until one is trained and activated"
        )
    metrics: dict[str, Any] = {}
    path = mapped["tmp"]
    if mapped["model_dir"] is not None:
        path = mapped["model_dir"]
        metrics = json.loads((path / "metrics.json").read_text())
    with session_scope(url) as db:
        if mapped["before"] is None:
            register_model_version(
                db, store_id=STORE_ID, path=str(path), metrics=metrics, version="browser-first"
            )
        register_model_version(
            db, store_id=STORE_ID, path=str(path), metrics=metrics, version="browser-second",
            activate=False,
        )  # fmt: skip
    page.goto(f"/stores/{STORE_ID}/mapping")

    # the piece is listed with its scores and drawn over the plan
    row = page.get_by_test_id("pieces").locator("tr", has_text=piece_id)
    blocked = page.get_by_test_id(f"blocked-{piece_id}")
    expect(blocked).to_have_text(re.compile(r"^\d+ %$"))
    expect(page.get_by_test_id(f"piece-{piece_id}")).to_be_visible()
    row.get_by_role("button", name="Correct").click()

    # a 5 degree turn: the piece is now placed by hand and its score is the plan's, its depth
    # against the shelves included
    page.get_by_role("button", name="Turn 5° counter-clockwise").click()
    expect(
        page.get_by_role("status").filter(has_text=f"Piece {piece_id} turned +5°")
    ).to_contain_text("m from the shelves")
    m = page.request.get(f"/api/stores/{STORE_ID}/mapping").json()
    p = next(q for q in m["pieces"] if q["id"] == piece_id)
    assert p["placement"]["method"] == "moved" and p["placement"]["scan_m"] is not None
    expect(page.get_by_test_id(f"method-{piece_id}")).to_have_text("your drag / turn")
    turned = round(100 * p["placement"]["blocked_frac"])
    expect(blocked).to_have_text(f"{turned} %")

    # dragged so its middle keyframe lands inside the largest shelf: its score goes up
    store = page.request.get(f"/api/stores/{STORE_ID}").json()
    shelf = max(
        (np.asarray(o["polygon"], float) for o in store["obstacles"]),
        key=lambda poly: np.ptp(poly[:, 0]) * np.ptp(poly[:, 1]),
    )
    target = (shelf.min(0) + shelf.max(0)) / 2
    mid = p["path"][len(p["path"]) // 2]
    plan = page.get_by_test_id("mapping-plan")
    box = plan.bounding_box()
    assert box is not None
    page.mouse.move(*_screen(box, store, *mid))
    page.mouse.down()
    page.mouse.move(*_screen(box, store, mid[0] + 0.3, mid[1]), steps=2)
    page.mouse.move(*_screen(box, store, *target), steps=8)
    page.mouse.up()
    expect(page.get_by_role("status").filter(has_text=f"Piece {piece_id} moved by")).to_be_visible()
    m = page.request.get(f"/api/stores/{STORE_ID}/mapping").json()
    p = next(q for q in m["pieces"] if q["id"] == piece_id)
    moved_mid = p["path"][len(p["path"]) // 2]
    assert np.hypot(moved_mid[0] - target[0], moved_mid[1] - target[1]) < 0.3, (moved_mid, target)
    dragged = round(100 * p["placement"]["blocked_frac"])
    assert dragged > turned
    expect(blocked).to_have_text(f"{dragged} %")
    screenshot(page, "mapping")

    # the model versions: the newest (not active) can be switched to
    table = page.get_by_test_id("model-versions")
    second = table.locator('tr[data-version="browser-second"]')
    expect(second).to_have_attribute("data-active", "false")
    expect(table.locator('tr[data-active="true"]')).to_have_count(1)
    if metrics.get("val", {}).get("posenet"):
        pos = metrics["val"]["posenet"]["pos_mean_m"]
        expect(second).to_contain_text(f"{pos:.2f} /")
    second.get_by_role("button", name="Activate version browser-second").click()
    expect(page.get_by_test_id("model-message")).to_contain_text("browser-second is active")
    expect(second).to_have_attribute("data-active", "true")
    expect(second.locator(".badge-active")).to_have_text("active")
    expect(table.locator('tr[data-active="true"]')).to_have_count(1)
    expect(page.get_by_test_id("no-active-model")).to_have_count(0)
    with session_scope(url, writes=False) as db:
        active = get_active_model_version(db, store_id=STORE_ID)
        assert active is not None and active.version == "browser-second"

    # a model from too little material (the two-tour model's smoothed held-out figures) is
    # marked provisional; activated by hand, the page says its sessions wait for review
    weak = {**metrics, "held_out": {"frames": 180, "zone_acc": 0.63, "pos_median_m": 1.84}}
    with session_scope(url) as db:
        register_model_version(
            db, store_id=STORE_ID, path=str(path), metrics=weak, version="browser-weak",
            activate=False,
        )  # fmt: skip
    page.reload()
    weak_row = table.locator('tr[data-version="browser-weak"]')
    expect(weak_row.locator(".badge-provisional")).to_have_text("provisional")
    expect(weak_row).to_contain_text("1.84 m · 63 %")
    expect(page.get_by_test_id("provisional-model")).to_have_count(0)
    weak_row.get_by_role("button", name="Activate version browser-weak").click()
    expect(page.get_by_test_id("provisional-model")).to_contain_text(
        "Version browser-weak is provisional, so every session it localizes waits for review. "
        "On stretches of its mapping videos it did not train on, it finds the right zone for "
        "63 % of frames"
    )
    page.locator("#model-versions").scroll_into_view_if_needed()
    screenshot(page, "model-provisional")
    second.get_by_role("button", name="Activate version browser-second").click()
    expect(second).to_have_attribute("data-active", "true")
    expect(page.get_by_test_id("provisional-model")).to_have_count(0)


@pytest.fixture
def mapped_tail_back(stack: Stack) -> Iterator[str]:
    """A mapped video whose one piece is placed but whose last 5 keyframes run back the way the
    cart came while the camera keeps looking ahead (SfM's path wrong at a piece's end)."""
    url = stack.settings.sqlalchemy_url
    piece = _mapped_piece(stack)
    mv_id, f = _add_mapped_video(stack, "tail.mp4", "c", 1)
    xy = np.asarray(piece["xy"])
    xy[-5:] = 2 * xy[-6] - xy[-5:]  # the tail mirrored back through the keyframe before it
    pl = piece["candidate"]
    piece.update(
        {"id": f"{mv_id}.0", "run_id": mv_id, "xy": xy.tolist(), "placement": pl,
         "status": "placed"}
    )  # fmt: skip
    last = int(piece["frames"][-1]) + 1
    run = {"run_id": mv_id, "video": "tail.mp4", "fps": 10.0, "n_frames": last, "width": 320,
           "height": 240, "keyframes": len(xy), "depth": True}  # fmt: skip
    f.write_text(json.dumps({"version": 1, "runs": [run], "pieces": [piece], "unplaced_spans": []}))
    yield f"{piece['frames'][-5] / 10:.1f}–{last / 10:.1f} s"
    with session_scope(url) as db:
        db.execute(delete(MappingVideo).where(MappingVideo.id == mv_id))
    f.unlink(missing_ok=True)


def test_admin_sees_which_placed_stretch_labels_nothing(
    page: Page, stack: Stack, mapped_tail_back: str
) -> None:
    """The store page lists the stretch with its video and time, and says that re-recording it
    helps and moving the piece does not."""
    page.goto(f"/stores/{STORE_ID}/mapping")
    item = page.get_by_test_id("unlabelled").locator("li")
    expect(item).to_have_count(1)
    expect(item).to_have_text(f"tail.mp4: {mapped_tail_back}")
    expect(page.get_by_text("Moving the piece does not help")).to_be_visible()
