"""A store owner onboards a store with no model, all in the browser: uploads a mapping video and
its depth frames, watches the `map` job's progress, sees the pieces over the plan, turns one,
places a waiting one with two points on the plan, accepts, watches the labels and training job, and sees the new model version active.

The store is a copy of the stack's tiny store under its own id, with no model. The video is the
first 45 s of that store's mapping tour `train-00` (pose-free, as the generator writes it); the
real worker maps it with SfM and trains on the labels (the accept's own settings)."""

from __future__ import annotations

import re
import zipfile
from collections.abc import Iterator
from pathlib import Path

import cv2
import pytest
from playwright.sync_api import Page, expect
from sqlalchemy import delete

from backend.db.session import session_scope
from backend.jobs.models import Job
from backend.mapping.models import MappingVideo
from backend.modelversions.models import ModelVersion
from backend.stores.models import Store
from backend.stores.service import upsert_store
from backend.stores.spec import StoreSpec
from tests.browser.conftest import screenshot
from tests.browser.stack import Stack
from worker.sim.truth import mapping_truth

pytestmark = [pytest.mark.browser, pytest.mark.slow]

STORE = "onboard-check"
SECONDS = 45
FRAMES = SECONDS * 10  # mapping videos are 10 fps
PX_PER_M = 20  # the plan's SVG units per metre (frontend/src/components/FloorPlan.tsx)


def _cut(video: Path, depth: Path, out: Path, frames: int) -> tuple[Path, Path]:
    """The first `frames` frames of a mapping video (mp4v, as a phone app might write it) and a
    ZIP of their depth PNGs."""
    cap = cv2.VideoCapture(str(video))
    fps = cap.get(cv2.CAP_PROP_FPS)
    w, h = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
    mp4 = out / "walk.mp4"
    wr = cv2.VideoWriter(str(mp4), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    for _ in range(frames):
        ok, img = cap.read()
        assert ok
        wr.write(img)
    wr.release()
    cap.release()
    zp = out / "walk_depth.zip"
    with zipfile.ZipFile(zp, "w", zipfile.ZIP_STORED) as zf:
        for i in range(frames):
            zf.write(depth / f"{i:06d}.png", f"{i:06d}.png")
    return mp4, zp


@pytest.fixture
def new_store(stack: Stack, store_dir: Path, tmp_path: Path) -> Iterator[tuple[Path, Path]]:
    """A store with a plan and zones but no model, and a cut of a mapping video for it."""
    spec = StoreSpec.load(store_dir / "store.json")
    spec = spec.model_copy(update={"slug": STORE, "name": "Onboarding check"})
    url = stack.settings.sqlalchemy_url
    with session_scope(url) as db:
        upsert_store(db, spec=spec, stores_root=stack.settings.stores_dir, source_dir=store_dir)
    files = _cut(
        store_dir / "mapping" / "train-00.mp4",
        store_dir / "mapping" / "train-00_depth",
        tmp_path,
        FRAMES,
    )
    yield files
    with session_scope(url) as db:
        for table in (Job, MappingVideo, ModelVersion):
            db.execute(delete(table).where(table.store_id == STORE))
        db.execute(delete(Store).where(Store.id == STORE))


def spec_height(store_dir: Path) -> float:
    return float(StoreSpec.load(store_dir / "store.json").height_m)


def _click_plan(page: Page, x: float, y: float, height_m: float) -> None:
    """Click the mapping plan at store metres (x, y), as the admin would."""
    sx, sy = page.get_by_test_id("mapping-plan").evaluate(
        """(svg, [ux, uy]) => {
            const p = svg.createSVGPoint();
            p.x = ux;
            p.y = uy;
            const q = p.matrixTransform(svg.getScreenCTM());
            return [q.x, q.y];
        }""",
        [x * PX_PER_M, (height_m - y) * PX_PER_M],
    )
    page.mouse.click(sx, sy)


def test_owner_uploads_a_mapping_video_checks_the_pieces_and_gets_a_model(
    page: Page, stack: Stack, store_dir: Path, new_store: tuple[Path, Path]
) -> None:
    video, depth = new_store
    page.goto(f"/stores/{STORE}/mapping")
    expect(page.get_by_test_id("no-active-model")).to_contain_text(
        "uploads for this store are refused until one is trained and activated"
    )
    expect(page.get_by_text("No mapping video yet.")).to_be_visible()

    # upload the video and its depth: the map job's progress shows in the video's row
    page.get_by_test_id("mapping-video-file").set_input_files(str(video))
    page.get_by_test_id("mapping-depth-file").set_input_files(str(depth))
    page.get_by_role("button", name="Upload and map").click()
    expect(
        page.get_by_role("status").filter(
            has_text=re.compile(r"walk\.mp4 uploaded; map job \d+ queued\.")
        )
    ).to_be_visible()
    videos = page.get_by_test_id("mapping-videos")
    expect(videos.get_by_role("progressbar", name="mapping of walk.mp4")).to_be_visible()
    screenshot(page, "mapping-progress")
    row = videos.locator("tr", has_text="walk.mp4")
    expect(row.locator(".badge")).to_have_text("mapped", timeout=300_000)
    expect(videos.get_by_role("progressbar")).to_have_count(0)
    expect(row).to_contain_text(str(FRAMES))  # every depth frame arrived

    # the pieces are listed and drawn, without a reload
    m = page.request.get(f"/api/stores/{STORE}/mapping").json()
    placed = [p for p in m["pieces"] if p["status"] == "placed"]
    assert placed, m["pieces"]
    piece = placed[0]["id"]
    expect(page.get_by_test_id(f"piece-{piece}")).to_be_visible()
    expect(row).to_contain_text(f"{len(placed)} of {len(m['pieces'])}")
    for p in placed:  # a piece chained from another names that one by the file too
        if p["placement"].get("chained_from"):
            expect(page.get_by_test_id(f"method-{p['id']}")).to_contain_text("(walk.mp4 #")
    unplaced = [p for p in m["pieces"] if p["status"] != "placed"]
    if unplaced:  # what the owner would re-record, with the video time
        # named by the file the owner uploaded, not by the video's id
        expect(page.get_by_test_id("unplaced").locator("li").first).to_have_text(
            re.compile(r"^walk\.mp4: \d+\.\d–\d+\.\d s, ")
        )

    # the admin turns a piece a little; its score follows
    piece_row = page.get_by_test_id(f"row-{piece}")
    # named by the owner's file and its number in it
    name = f"walk.mp4 #{piece.rsplit('.', 1)[1]}"
    expect(piece_row.locator("td").first).to_have_text(name)
    piece_row.get_by_role("button", name="Correct").click()
    expect(page.get_by_test_id("piece-tools")).to_contain_text(f"Correcting {name}:")
    page.get_by_role("button", name="Turn 5° counter-clockwise").click()
    # the turn rescores the piece and chains the run's later pieces from it again: seconds on a
    # loaded machine (CI beside a mapping bench, load 6-8, once took more than 5 s)
    expect(page.get_by_role("status").filter(has_text=f"Piece {name} turned +5°")).to_be_visible(
        timeout=60_000
    )
    expect(page.get_by_test_id(f"method-{piece}")).to_have_text("your drag / turn")

    # the admin places the longest waiting piece (or the next, if its path cannot fit) with two
    # points: where its first and last keyframes were. How much of a 45 s clip the search places
    # differs between machines (on one, only the piece turned above: 15 labelled frames, fewer
    # than training needs, and the accept job failed); the points make the labels enough.
    waiting = sorted(
        (
            p
            for p in page.request.get(f"/api/stores/{STORE}/mapping").json()["pieces"]
            if p["status"] != "placed"
        ),
        key=lambda p: -len(p["frames"]),
    )
    truth = mapping_truth(store_dir)["train-00"]
    height_m = spec_height(store_dir)
    placed_by_points = None
    for w in waiting[:3]:  # a piece whose own path cannot fit two points is refused in words
        wname = f"walk.mp4 #{w['id'].rsplit('.', 1)[1]}"
        page.get_by_test_id(f"row-{w['id']}").get_by_role("button", name="Correct").click()
        expect(page.get_by_test_id("piece-tools")).to_contain_text(f"Correcting {wname}:")
        for f in (w["frames"][0], w["frames"][-1]):
            _click_plan(page, float(truth["x"][f]), float(truth["y"][f]), height_m)
        answer = page.get_by_role("status").filter(
            has_text=re.compile(rf"Piece {re.escape(wname)} (placed from your points|not placed)")
        )
        expect(answer).to_be_visible(timeout=60_000)
        if "placed from your points" in answer.inner_text():
            placed_by_points = w["id"]
            break
    if waiting:
        assert placed_by_points, "none of the three longest waiting pieces fits its true points"
        expect(page.get_by_test_id(f"method-{placed_by_points}")).to_have_text("your points")

    # the video's row counts the pieces placed now, the admin's included
    now = page.request.get(f"/api/stores/{STORE}/mapping").json()["pieces"]
    n_placed = sum(p["status"] == "placed" for p in now)
    assert n_placed > len(placed) or not waiting
    expect(page.get_by_test_id(f"placed-{now[0]['mapping_video_id']}")).to_have_text(
        f"{n_placed} of {len(now)}"
    )
    # the page says beforehand how many frames the accept will label (the API refuses fewer
    # than training needs, and the button is off)
    mapping = page.request.get(f"/api/stores/{STORE}/mapping").json()
    promised = mapping["labelled_frames"]
    assert promised >= 20, promised
    # a 45 s clip from the entrance does not pass every zone: the page names those it missed
    assert mapping["zones_missing"], mapping["zones_missing"]
    expect(page.get_by_test_id("zones-missing")).to_contain_text(
        ", ".join(mapping["zones_missing"])
    )
    expect(page.get_by_test_id("labelled-frames")).to_have_text(
        f"The placed pieces label {promised} frames (3 per second of placed video)."
    )
    # accept: labels, then a model trained and activated by the job; its progress shows
    page.get_by_test_id("accept").click()
    expect(
        page.get_by_role("status").filter(has_text="writes the labels and trains a model")
    ).to_be_visible()
    expect(page.get_by_role("progressbar", name="labels and training")).to_be_visible()
    # a reload does not lose the job: the page finds the store's accept job and follows it
    # (labels and training take minutes; the reload a second)
    page.reload()
    expect(page.get_by_role("progressbar", name="labels and training")).to_be_visible()
    expect(
        page.get_by_role("status").filter(has_text="wrote the labels and trained a model")
    ).to_be_visible(timeout=600_000)
    expect(page.get_by_test_id("accept-job")).to_contain_text("succeeded")
    table = page.get_by_test_id("model-versions")
    expect(table.locator('tr[data-active="true"]')).to_have_count(1)
    expect(page.get_by_test_id("no-active-model")).to_have_count(0)
    expect(page.get_by_test_id("mapping-page")).to_contain_text(
        "This store has an active localization model."
    )
    screenshot(page, "mapping-accepted")
    store = page.request.get(f"/api/stores/{STORE}").json()
    assert store["has_model"] is True
    versions = page.request.get(f"/api/stores/{STORE}/models").json()
    assert len(versions) == 1 and versions[0]["active"] is True, versions
    # trained on the mapping's own labels, no pose file, and judged on its held-out blocks
    assert versions[0]["labels_source"] == "sfm", versions
    assert versions[0]["train_frames"] > 0 and versions[0]["held_out_zone_acc_pct"] is not None
    expect(table.locator('tr[data-active="true"]')).to_contain_text(versions[0]["version"])
