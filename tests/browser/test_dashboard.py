"""A store manager reads the dashboard, narrows it with filters that stay in the URL, and exports."""

from __future__ import annotations

import csv
import io
import re

import pytest
from playwright.sync_api import Locator, Page, expect

from tests.browser.conftest import TABLET, screenshot

pytestmark = pytest.mark.browser

# these stories read the stack's simulated sessions: opted in, as the dashboard asks
SIM = "sources=localized,simulated"
API_SIM = "sources=localized&sources=simulated"


def _settled(page: Page) -> Locator:
    heat = page.get_by_test_id("heatmap")
    expect(heat).to_have_attribute("data-busy", "0", timeout=30_000)
    return heat


def _heat_state(page: Page) -> tuple[int, str, str]:
    heat = _settled(page)
    layer = page.get_by_test_id("heatmap-layer")
    return (
        int(heat.get_attribute("data-sessions") or -1),
        heat.get_attribute("data-total") or "",
        layer.get_attribute("href") or "",
    )


def test_heatmap_changes_with_filters_kept_in_the_url(page: Page) -> None:
    page.goto(f"/dashboard?store_id=demo&{SIM}")
    expect(page.get_by_test_id("heatmap-layer")).to_be_visible(timeout=30_000)
    expect(page.get_by_test_id("dwell-chart")).to_have_attribute("data-ready", "1", timeout=60_000)
    expect(page.get_by_test_id("transitions-chart")).to_have_attribute("data-ready", "1")
    screenshot(page, "dashboard")
    sessions_all, total_all, image_all = _heat_state(page)
    assert sessions_all >= 50, "the fixture registers 60 simulated sessions"

    page.get_by_test_id("hour-from").select_option("9")
    page.get_by_test_id("hour-to").select_option("11")
    expect(page).to_have_url(re.compile(r"hours=9-11"))
    expect(page.get_by_test_id("heatmap")).not_to_have_attribute("data-sessions", str(sessions_all))
    sessions_morning, total_morning, image_morning = _heat_state(page)
    assert 0 < sessions_morning < sessions_all
    assert total_morning != total_all
    assert image_morning != image_all, "the drawn heatmap itself must change"

    # the filters live in the URL: a reload shows the same selection
    page.reload()
    expect(page.get_by_test_id("hour-from")).to_have_value("9")
    assert _heat_state(page)[0] == sessions_morning

    # switching the metric to visits redraws the layer for the same sessions
    page.get_by_role("button", name="Visits").click()
    expect(page).to_have_url(re.compile(r"metric=visits"))
    expect(page.get_by_test_id("heatmap")).not_to_have_attribute("data-total", total_morning)
    assert _heat_state(page)[0] == sessions_morning

    page.set_viewport_size(TABLET)
    page.get_by_role("button", name="Time").click()
    _settled(page)
    screenshot(page, "dashboard-tablet")


def test_dwell_csv_export_downloads_the_filtered_rows(page: Page) -> None:
    page.goto(f"/dashboard?store_id=demo&weekdays=6,7&{SIM}")
    expect(page.get_by_test_id("dwell-chart")).to_have_attribute("data-ready", "1", timeout=60_000)
    with page.expect_download() as info:
        page.get_by_test_id("export-dwell-csv").first.click()
    download = info.value
    assert download.suggested_filename.endswith(".csv")
    rows = list(csv.DictReader(io.StringIO(download.path().read_text(encoding="utf-8"))))

    store = page.request.get("/api/stores/demo").json()
    assert len(rows) == len(store["zones"]), "one row per zone"
    assert {r["zone_name"] for r in rows} == {z["name"] for z in store["zones"]}
    # the download carries the dashboard's filters: the weekend only, as the API reports it
    weekend = page.request.get(
        f"/api/analytics/dwell?store_id=demo&weekdays=6&weekdays=7&{API_SIM}"
    ).json()
    everything = page.request.get(f"/api/analytics/dwell?store_id=demo&{API_SIM}").json()
    exported = sum(float(r["total_s"]) for r in rows)
    # the CSV rounds seconds to 0.1 s: at most 0.05 s off per row
    assert exported == pytest.approx(weekend["total_s"], abs=0.05 * len(rows))
    assert exported < everything["total_s"]


def _visits_csv(page: Page) -> list[dict[str, str]]:
    with page.expect_download() as info:
        page.get_by_label("Download zone visits as CSV").click()
    return list(csv.DictReader(io.StringIO(info.value.path().read_text(encoding="utf-8"))))


def test_visits_export_follows_the_pass_through_threshold(page: Page) -> None:
    page.goto(f"/dashboard?store_id=demo&hours=12-15&{SIM}")
    expect(page.get_by_test_id("dwell-chart")).to_have_attribute("data-ready", "1", timeout=60_000)
    hours = "&".join(f"hours={h}" for h in range(12, 16))
    rows = _visits_csv(page)
    dwell = page.request.get(f"/api/analytics/dwell?store_id=demo&{hours}&{API_SIM}").json()
    assert dwell["min_visit_s"] == 5
    assert len(rows) == sum(z["visits"] for z in dwell["zones"])
    assert len({r["session_id"] for r in rows}) == dwell["sessions"]
    assert min(float(r["duration_s"]) for r in rows) >= 5

    # counting every stay, however short, gives more visits, in the table and the file alike
    page.get_by_label("Count a visit after").select_option("0")
    expect(page).to_have_url(re.compile(r"min_visit_s=0"))
    every = page.request.get(
        f"/api/analytics/dwell?store_id=demo&{hours}&min_visit_s=0&{API_SIM}"
    ).json()
    rows_all = _visits_csv(page)
    assert len(rows_all) == sum(z["visits"] for z in every["zones"]) > len(rows)
