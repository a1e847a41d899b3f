"""A store manager reads the dashboard at a glance: real data by default, a heatmap that
explains itself, one empty state, and pages that say which role they need."""

from __future__ import annotations

import base64
import io
import re
import time
from pathlib import Path

import pytest
from PIL import Image
from playwright.sync_api import Browser, BrowserContext, Page, expect

from backend.loadtest.first_paint import api_only_once, first_paint_once
from tests.browser.conftest import login
from tests.browser.stack import Stack
from tests.conftest import REPO

pytestmark = pytest.mark.browser

DOC_SHOTS = REPO / "docs" / "images" / "screenshots"
ALL = "localized,simulated,ground_truth"


def _doc_shot(page: Page, name: str, selector: str | None = None) -> None:
    """Screenshots for the README (docs/images/screenshots), refreshed by every run."""
    DOC_SHOTS.mkdir(parents=True, exist_ok=True)
    # the sticky header and filter bar would cover the top of a panel's picture
    page.add_style_tag(content="header.top, .filters { position: static !important; }")
    target = page.locator(selector) if selector else page
    target.screenshot(path=str(DOC_SHOTS / f"{name}.png"))


def _watch(page: Page) -> tuple[list[str], list[str]]:
    errors: list[str] = []
    unauthorized: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("response", lambda r: r.status == 401 and unauthorized.append(r.url))
    return errors, unauthorized


def _settled(page: Page) -> None:
    expect(page.get_by_test_id("heatmap")).to_have_attribute("data-busy", "0", timeout=30_000)


def test_each_role_sees_only_its_pages_and_one_sentence_elsewhere(
    context: BrowserContext, stack: Stack
) -> None:
    page = context.new_page()
    errors, unauthorized = _watch(page)
    page.goto("/dashboard")
    expect(page.get_by_role("button", name="Sign in")).to_be_visible()
    assert not [u for u in unauthorized if u.endswith("/api/auth/me")], "no 401 on a fresh load"

    cases = [
        ("uploader", "/dashboard", "manager or analyst", {"Sessions", "Upload"}),
        ("analyst", "/upload", "uploader", {"Dashboard", "Sessions", "Stores"}),
        ("manager", "/stores/demo/setup", "admin", {"Dashboard", "Sessions", "Stores"}),
    ]
    for i, (role, url, needed, nav_links) in enumerate(cases):
        if i:
            page.get_by_role("button", name="Sign out").click()
        login(page, stack.url, role)
        nav = page.get_by_role("navigation", name="Main")
        assert set(nav.get_by_role("link").all_inner_texts()) == nav_links, role
        page.goto(url)
        expect(page.get_by_role("heading", level=1)).to_have_text(
            f"You need the {needed} role to see this page"
        )
        expect(page.get_by_role("alert")).to_have_count(0)  # no "Something went wrong" boxes
        expect(page.get_by_text("Something went wrong")).to_have_count(0)
    assert not errors


def _ingested(page: Page) -> int:
    """Sessions of every source once the API has ingested the stack's simulated week."""
    url = "/api/analytics/dwell?store_id=demo&" + "&".join(f"sources={s}" for s in ALL.split(","))
    seen: list[int] = []
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        seen.append(page.request.get(url).json()["sessions"])
        if len(seen) >= 3 and seen[-1] == seen[-3] and seen[-1] >= 50:
            return seen[-1]
        time.sleep(1.0)
    raise AssertionError(f"the simulated sessions were not ingested: {seen}")


def test_real_sessions_by_default_simulated_ones_opt_in_with_a_banner(page: Page) -> None:
    errors, _ = _watch(page)
    everything = _ingested(page)
    real = page.request.get("/api/analytics/dwell?store_id=demo").json()["sessions"]
    assert everything >= real + 50, "the stack registers 60 simulated sessions"

    page.goto("/dashboard?store_id=demo")
    _settled(page)
    heat = page.get_by_test_id("heatmap")
    expect(heat).to_have_attribute("data-sessions", str(real))
    expect(page.get_by_test_id("source-localized")).to_be_checked()
    expect(page.get_by_test_id("source-simulated")).not_to_be_checked()
    expect(page.get_by_test_id("simulated-banner")).to_have_count(0)
    if real == 0:
        # the one empty state names the filter to loosen
        empty = page.get_by_test_id("no-match").first
        expect(empty).to_contain_text("No sessions match these filters")
        expect(empty).to_contain_text("include simulated sessions")

    page.get_by_test_id("source-simulated").check()
    expect(page).to_have_url(
        re.compile(r"sources=localized%2Csimulated|sources=localized,simulated")
    )
    expect(page.get_by_test_id("simulated-banner")).to_contain_text("simulated")
    _settled(page)
    assert int(heat.get_attribute("data-sessions") or 0) >= real + 50

    # the comparison: the last 7 days with data against the 7 before, never the whole range
    cards = page.get_by_test_id("compare-cards")
    expect(cards).to_be_visible(timeout=30_000)
    # the three dates in one read: after the source toggle the panel re-renders with the new
    # data's periods, and three separate reads once took b_to from before and b_from from after
    # it (5 days); within one render the periods always span 6 days
    b_from, b_to, a_to = page.evaluate(
        """() => ["compare-b_from", "compare-b_to", "compare-a_to"].map(
            (id) => document.querySelector(`[data-testid="${id}"]`).value)"""
    )
    days = (
        time.mktime(time.strptime(b_to, "%Y-%m-%d"))
        - time.mktime(time.strptime(b_from, "%Y-%m-%d"))
    ) / 86400
    assert round(days) == 6 and a_to < b_from

    # dates cannot be inverted: each end bounds the other, a later start drags the end along
    page.get_by_test_id("date-to").fill("2026-03-10")
    expect(page.get_by_test_id("date-from")).to_have_attribute("max", "2026-03-10")
    page.get_by_test_id("date-from").fill("2026-03-20")
    expect(page.get_by_test_id("date-to")).to_have_value("2026-03-20")

    # an empty selection: every chart shows the same empty state, the Sankey does not throw
    page.goto(
        f"/dashboard?store_id=demo&sources={ALL}&date_from=2001-01-01&date_to=2001-01-02&flow=sankey"
    )
    _settled(page)
    expect(page.get_by_test_id("no-match").first).to_contain_text("widen the dates")
    for panel in ("heatmap-panel", "dwell-panel", "transitions-panel", "occupancy-panel"):
        expect(page.locator(f"#{panel}").get_by_test_id("no-match")).to_be_visible()
    assert not errors, errors


def _heat_png(page: Page) -> Image.Image:
    href = page.get_by_test_id("heatmap-layer").get_attribute("href") or ""
    assert href.startswith("data:image/png;base64,")
    return Image.open(io.BytesIO(base64.b64decode(href.split(",", 1)[1]))).convert("RGBA")


def test_the_heatmap_lies_on_walkable_floor_and_answers_a_hover(page: Page) -> None:
    store = page.request.get("/api/stores/demo").json()
    shelves = [o for o in store["obstacles"] if len(o["polygon"]) >= 3]
    assert shelves, "the demo store has shelves"
    _ingested(page)
    page.goto(f"/dashboard?store_id=demo&sources={ALL}")
    _settled(page)
    grid = page.request.get(
        "/api/analytics/heatmap?store_id=demo&sources=simulated&sources=localized&sources=ground_truth"
    ).json()
    img = _heat_png(page)
    px_per_m = img.width / (grid["extent"][1] - grid["extent"][0])

    def alpha_at(x: float, y: float) -> int:
        col = min(img.width - 1, int((x - grid["extent"][0]) * px_per_m))
        row = min(img.height - 1, int((grid["extent"][3] - y) * px_per_m))
        return int(img.getpixel((col, row))[3])  # type: ignore[index]

    # no heat inside any shelf: sample a 3 x 3 lattice inside each (inset from its edges)
    for ob in shelves:
        xs = [p[0] for p in ob["polygon"]]
        ys = [p[1] for p in ob["polygon"]]
        x0, x1, y0, y1 = min(xs), max(xs), min(ys), max(ys)
        for fx in (0.3, 0.5, 0.7):
            for fy in (0.3, 0.5, 0.7):
                assert alpha_at(x0 + fx * (x1 - x0), y0 + fy * (y1 - y0)) == 0, ob
    # ... while the walkable floor carries it
    assert img.getchannel("A").getextrema()[1] > 150

    # hover the busiest cell: the tooltip gives its value with the unit, and its zone
    values = grid["values"]
    iy, ix = max(
        ((r, c) for r in range(grid["ny"]) for c in range(grid["nx"])),
        key=lambda rc: values[rc[0]][rc[1]],
    )
    cx, cy = (ix + 0.5) * grid["cell_m"], (iy + 0.5) * grid["cell_m"]
    svg = page.locator("#heatmap-panel svg.floorplan")

    def point() -> tuple[float, float]:
        box = svg.bounding_box()
        assert box
        return (
            box["x"] + cx / store["width_m"] * box["width"],
            box["y"] + (1 - cy / store["height_m"]) * box["height"],
        )

    # bring the cell to the middle of the window (clear of the sticky header and filters)
    page.evaluate("dy => window.scrollBy(0, dy)", point()[1] - 500)
    page.mouse.move(*point())
    tip = page.get_by_test_id("heat-tip")
    expect(tip).to_contain_text(re.compile(r"\d+(\.\d+)? s per m²"))
    zone_names = {z["name"].split(":")[0] for z in store["zones"]}
    assert tip.locator("strong").inner_text() in zone_names | {"outside the zones"}
    expect(page.get_by_test_id("heat-legend")).to_contain_text("s per m²")
    _doc_shot(page, "dashboard-heatmap", "#heatmap-panel")

    # the alternative view: each zone filled by its share of dwell time
    page.get_by_role("button", name="Zones", exact=True).click()
    expect(page.get_by_test_id("heatmap")).to_have_attribute("data-view", "zones")
    _settled(page)
    fills = page.locator("#heatmap-panel polygon.zone-fill")
    expect(fills).to_have_count(len(store["zones"]))
    assert len({fills.nth(i).get_attribute("fill") for i in range(fills.count())}) > 2
    expect(page.get_by_test_id("heat-legend")).to_contain_text("of dwell time")
    _doc_shot(page, "dashboard-zones", "#heatmap-panel")

    # large exports say their size before they start
    expect(page.get_by_test_id("export-about-trajectories")).to_contain_text(
        re.compile(r"[\d,]+ rows, about [\d.]+ (kB|MB)")
    )

    # charts keep their toolbars out of the Tab order
    expect(page.get_by_test_id("dwell-chart")).to_have_attribute("data-ready", "1", timeout=60_000)
    focusable = page.evaluate(
        """() => [...document.querySelectorAll('.plot a, .plot button, .plot [tabindex]')]
              .filter(el => el.tabIndex >= 0).length"""
    )
    assert focusable == 0


def test_first_paint_after_login(browser: Browser, context: BrowserContext, stack: Stack) -> None:
    """Sign in to the heatmap drawn on demo-like data (60 simulated sessions) with the
    first-paint bench's own measurement: the stores and the heatmap are requested first and
    alone, the panels below follow, and every step is timed from the login answer."""
    warm = context.new_page()
    login(warm, stack.url, "manager")
    _ingested(warm)
    warm.close()
    run = first_paint_once(
        browser,
        stack.url,
        "manager",
        "demo-manager-pass",
        f"/dashboard?store_id=demo&sources={ALL}",
    )
    api = api_only_once(stack.url, "manager", "demo-manager-pass", run.heatmap_url)
    print(
        f"first paint {run.first_paint_s:.2f} s from the login answer (API alone {api:.3f} s);"
        f" all panels {run.all_panels_s:.2f} s; {run.api_calls} API calls;"
        f" load {Path('/proc/loadavg').read_text()}"
    )
    # the heatmap's request goes first and alone; the other panels follow once it is drawn
    assert run.calls_before_paint[:3] == ["auth/login", "stores", "analytics/heatmap"], run
    assert "simulated" in run.heatmap_url  # the page asked for what its URL says
    # How long it takes is printed, not asserted: wall-clock limits in tests fail on a busy
    # machine. `egocart bench first-paint` measures it against the API alone in one run.
    assert 0 < run.stores_s <= run.seen_s <= run.all_panels_s and run.first_paint_s > 0
    assert run.api_calls > 3 and api > 0
