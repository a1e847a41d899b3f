"""An administrator sets up a new store: size, floor plan image at scale, and a zone drawn by hand."""

from __future__ import annotations

import io
from pathlib import Path

import pytest
from PIL import Image, ImageDraw
from playwright.sync_api import Page, expect

from tests.browser.conftest import screenshot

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
    page.get_by_label("Short id").fill("corner-shop")
    page.get_by_label("Name").fill("Corner shop")
    page.get_by_label("Width (m)").fill("20")
    page.get_by_label("Depth (m)").fill("10")
    page.get_by_role("button", name="Create").click()
    expect(page.get_by_role("heading", level=1)).to_have_text("Set up Corner shop")

    page.get_by_label("Image (PNG or JPEG, spanning the whole store)").set_input_files(
        str(_plan(tmp_path))
    )
    page.get_by_role("button", name="Save floor plan").click()
    expect(page.get_by_test_id("setup-message")).to_contain_text("Floor plan saved")

    # a new store starts with one zone over the whole floor; replace it with a drawn one
    page.get_by_role("button", name="Remove zone Whole store").click()
    # draw a zone over the plan's top-left quarter: screen y grows down, store y grows up
    plan = page.get_by_test_id("setup-floorplan")
    box = plan.bounding_box()
    assert box is not None
    for fx, fy in ((0.05, 0.05), (0.5, 0.05), (0.5, 0.5), (0.05, 0.5)):
        plan.click(position={"x": box["width"] * fx, "y": box["height"] * fy})
    page.get_by_label("Zone name").fill("Bakery corner")
    page.get_by_label("Department").fill("bakery")
    page.get_by_role("button", name="Add zone (4 points)").click()
    page.get_by_role("button", name="Save zones").click()
    expect(page.get_by_test_id("setup-message")).to_contain_text("1 zone saved")
    screenshot(page, "store-setup")

    store = page.request.get("/api/stores/corner-shop").json()
    assert store["floorplan_url"]
    (zone,) = store["zones"]
    assert zone["name"] == "Bakery corner" and zone["department"] == "bakery"
    xs = [p[0] for p in zone["polygon"]]
    ys = [p[1] for p in zone["polygon"]]
    assert min(xs) == pytest.approx(1.0, abs=0.3) and max(xs) == pytest.approx(10.0, abs=0.3)
    assert min(ys) == pytest.approx(5.0, abs=0.3) and max(ys) == pytest.approx(9.5, abs=0.3)
    png = page.request.get(store["floorplan_url"])
    assert png.ok and Image.open(io.BytesIO(png.body())).size == (400, 200)


def test_a_new_store_without_sessions_shows_empty_states(page: Page) -> None:
    page.goto("/dashboard?store_id=corner-shop")
    if page.get_by_text("There is no store").count():
        pytest.skip("runs after the setup story that creates corner-shop")
    expect(page.get_by_text("No session matches these filters.")).to_be_visible(timeout=30_000)
    expect(page.get_by_text("No dwell in this selection.")).to_be_visible()
    expect(page.get_by_text("No session in this selection.")).to_be_visible()
    expect(page.get_by_text("Pick two periods to compare.")).to_be_visible()
