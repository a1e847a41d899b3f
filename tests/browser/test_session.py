"""An analyst replays one shopping trip: the cart marker follows the time slider."""

from __future__ import annotations

import re

import pytest
from playwright.sync_api import Page, expect

from tests.browser.conftest import DESKTOP, TABLET, screenshot

pytestmark = pytest.mark.browser


def test_sessions_list_and_playback(page: Page) -> None:
    page.goto("/sessions?source=simulated")
    table = page.get_by_test_id("sessions-table")
    expect(table.locator("tbody tr").first).to_be_visible()
    assert table.locator("tbody tr").count() >= 50
    screenshot(page, "sessions")
    table.locator("tbody tr a").first.click()

    expect(page.get_by_test_id("trajectory")).to_be_visible()
    marker = page.get_by_test_id("cart-marker").locator("g")
    start = marker.get_attribute("transform")
    time = page.get_by_test_id("playback-time")
    before = time.text_content() or ""
    assert before.startswith("0 s /")

    slider = page.get_by_test_id("time-slider")
    slider.focus()
    page.keyboard.press("End")  # keyboard reachable: the slider is a native range input
    expect(time).not_to_have_text(before)
    assert marker.get_attribute("transform") != start
    expect(page.get_by_test_id("zone-timeline")).to_be_visible()
    expect(page.get_by_test_id("session-dwell-table").locator("tbody tr").first).to_be_visible()

    page.keyboard.press("Home")
    assert marker.get_attribute("transform") == start
    screenshot(page, "session-playback")
    page.set_viewport_size(TABLET)
    screenshot(page, "session-tablet")
    page.set_viewport_size(DESKTOP)

    # the 3D scene is started on demand and opens in its own tab
    with page.context.expect_page(timeout=60_000) as popup:
        page.get_by_role("button", name="Open 3D view").click()
    scene = popup.value
    scene.wait_for_url(re.compile(r"^http://[^/]+:\d+/"), timeout=60_000)
    assert scene.url.rstrip("/") != page.url.rstrip("/")
    scene.close()
