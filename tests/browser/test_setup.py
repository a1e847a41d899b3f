"""An administrator sets up a new store: size, floor plan image at scale, and a zone drawn by hand."""

from __future__ import annotations

import io
from pathlib import Path

import pytest
from PIL import Image, ImageDraw
from playwright.sync_api import Page, expect

from tests.browser.conftest import csrf_headers, screenshot

pytestmark = pytest.mark.browser


def _plan(tmp_path: Path) -> Path:
    img = Image.new("RGB", (400, 200), "white")
    d = ImageDraw.Draw(img)
    for x in range(40, 400, 80):
        d.rectangle([x, 40, x + 20, 160], fill="#555555")  # shelves
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    path = tmp_path / "corner-plan.png"
    path.write_bytes(buf.getvalue())
    return path


def test_create_a_store_upload_its_plan_and_draw_a_zone(page: Page, tmp_path: Path) -> None:
    page.goto("/stores")
    page.get_by_role("button", name="New store…").click()
    slug = page.get_by_test_id("store-slug")
    # the pattern compiles in the browser (with the `v` flag) and is explained in words
    assert page.evaluate(
        "p => { try { new RegExp(`^(?:${p})$`, 'v'); return true } catch { return false } }",
        slug.get_attribute("pattern"),
    )
    slug.fill("Corner Shop!")
    assert not slug.evaluate("el => el.checkValidity()")
    assert "lowercase letters" in slug.evaluate("el => el.validationMessage")
    page.get_by_label("Short id").fill("corner-shop")
    page.get_by_label("Name").fill("Corner shop")
    page.get_by_label("Width (m)").fill("20")
    page.get_by_label("Depth (m)").fill("10")
    page.get_by_role("button", name="Create").click()
    expect(page.get_by_role("heading", level=1)).to_have_text("Set up Corner shop")

    page.get_by_label("Image (PNG or JPEG, spanning the whole store)").set_input_files(
        str(_plan(tmp_path))
    )
    plan = page.get_by_test_id("setup-floorplan")
    # the chosen image is on the drawing canvas at once, and stays after saving
    expect(plan.locator("image.plan-image")).to_have_count(1)
    page.get_by_role("button", name="Save floor plan").click()
    expect(page.get_by_test_id("setup-message")).to_contain_text("Floor plan saved")
    expect(plan.locator("image.plan-image")).to_have_count(1)

    # the default zone over the whole floor is said for what it is, and replaced by drawn zones
    expect(page.get_by_test_id("default-zone-note")).to_contain_text("Whole store")
    expect(page.get_by_role("button", name="Remove zone Whole store")).to_have_count(0)
    # a zone typed as coordinates (keyboard only), with a bad corner explained first
    typed = page.get_by_label("Or type the corners (x, y in metres)")
    typed.fill("11,1 19,1 19,4 25,4")
    typed.press("Enter")
    expect(page.get_by_role("alert")).to_contain_text("outside the 20 × 10 m plan")
    typed.fill("11,1 19,1 19,4 11,4")
    typed.press("Enter")
    page.get_by_label("Zone name").fill("Checkout")
    page.get_by_label("Department").fill("checkout")
    page.get_by_role("button", name="Add zone (4 points)").click()
    # draw a zone over the plan's top-left quarter: screen y grows down, store y grows up
    box = plan.bounding_box()
    assert box is not None
    for fx, fy in ((0.05, 0.05), (0.5, 0.05), (0.5, 0.5), (0.05, 0.5)):
        plan.click(position={"x": box["width"] * fx, "y": box["height"] * fy})
    page.get_by_label("Zone name").fill("Bakery corner")
    page.get_by_label("Department").fill("bakery")
    page.get_by_role("button", name="Add zone (4 points)").click()
    page.get_by_role("button", name="Save zones").click()
    expect(page.get_by_test_id("setup-message")).to_contain_text("2 zones saved")
    screenshot(page, "store-setup")

    store = page.request.get("/api/stores/corner-shop").json()
    assert store["floorplan_url"]
    typed_zone, zone = store["zones"]
    assert [p[0] for p in typed_zone["polygon"]] == [11, 19, 19, 11]
    assert "Whole store" not in {z["name"] for z in store["zones"]}
    assert zone["name"] == "Bakery corner" and zone["department"] == "bakery"
    xs = [p[0] for p in zone["polygon"]]
    ys = [p[1] for p in zone["polygon"]]
    assert min(xs) == pytest.approx(1.0, abs=0.3) and max(xs) == pytest.approx(10.0, abs=0.3)
    assert min(ys) == pytest.approx(5.0, abs=0.3) and max(ys) == pytest.approx(9.5, abs=0.3)
    png = page.request.get(store["floorplan_url"])
    assert png.ok and Image.open(io.BytesIO(png.body())).size == (400, 200)


def test_a_new_store_without_sessions_shows_empty_states(page: Page) -> None:
    # its own new store: the setup story above may run on another xdist worker's stack (this
    # test used to rely on it, and its skip check read the page before the stores had loaded)
    r = page.request.post(
        "/api/stores",
        data={"slug": "empty-shop", "name": "Empty shop", "width_m": 12, "height_m": 8},
        headers=csrf_headers(page),
    )
    assert r.status in (200, 201), r.text()
    page.goto("/dashboard?store_id=empty-shop")
    # one empty state everywhere, naming what to do
    for panel in ("heatmap-panel", "dwell-panel", "occupancy-panel", "compare-panel"):
        empty = page.locator(f"#{panel}").get_by_test_id("no-match")
        expect(empty).to_contain_text("No sessions match these filters", timeout=30_000)
