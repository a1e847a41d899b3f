"""A staff member uploads a cart video, watches it being processed, and sees where the cart went."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from playwright.sync_api import Page, Route, expect

from tests.browser.conftest import screenshot

pytestmark = pytest.mark.browser


def test_upload_a_demo_video_and_watch_it_complete(
    page: Page, store_dir: Path, model_dir: Path | None
) -> None:
    video = next((store_dir / "sessions").glob("*/video.mp4"))
    page.goto("/upload")
    page.get_by_test_id("upload-store").select_option("demo")
    page.get_by_test_id("upload-recorded-at").fill("2024-03-09T15:23")
    page.get_by_test_id("file-input").set_input_files(str(video))

    item = page.get_by_test_id("upload-item").first
    expect(item).to_contain_text(video.name)
    # the job runs in the real worker: decode, localize, smooth, write
    expect(item).to_have_attribute("data-phase", re.compile("done|failed"), timeout=200_000)
    expect(item.get_by_label(f"upload of {video.name}")).to_have_attribute("value", "100")
    page.locator("body").click(position={"x": 5, "y": 790})  # no focus ring in the picture
    screenshot(page, "upload")
    note = item.get_by_test_id("upload-note")

    if model_dir is None:
        # without a trained model the job must fail with the reason in words
        expect(item).to_have_attribute("data-phase", "failed")
        expect(note).to_contain_text("Processing failed:")
        expect(note).to_contain_text(re.compile("model", re.I))
        return

    expect(item).to_have_attribute("data-phase", "done")
    expect(note).to_contain_text("The session is ready.")
    item.get_by_test_id("session-link").click()

    expect(page.get_by_role("heading", level=1)).to_contain_text(
        re.compile("ready", re.I), timeout=30_000
    )
    trajectory = page.get_by_test_id("trajectory")
    expect(trajectory).to_be_visible()
    points = trajectory.get_attribute("d") or ""
    assert points.count("L") > 100, "the trajectory should have one vertex per sampled frame"
    dwell = page.get_by_test_id("session-dwell-table")
    expect(dwell.locator("tbody tr").first).to_be_visible(timeout=30_000)
    # the table shows every zone the localized cart spent time in, as the analytics API reports
    session_id = page.url.rsplit("/", 1)[1]
    api = page.request.get(
        f"/api/analytics/dwell?store_id=demo&session_ids={session_id}&min_visit_s=0"
    ).json()
    visited = [z["zone_name"] for z in api["zones"] if z["total_s"] > 0]
    assert visited and api["sessions"] == 1
    expect(dwell.locator("tbody tr")).to_have_count(len(visited))
    for name in visited:
        expect(dwell).to_contain_text(name)
    expect(page.get_by_test_id("camera-frame")).to_be_visible()
    screenshot(page, "session")


def test_uploading_the_same_video_again_keeps_one_copy(page: Page, store_dir: Path) -> None:
    video = next((store_dir / "sessions").glob("*/video.mp4"))
    page.goto("/upload")
    page.get_by_test_id("upload-store").select_option("demo")
    page.get_by_test_id("file-input").set_input_files(str(video))
    first = page.get_by_test_id("upload-item").first
    expect(first).not_to_have_attribute(
        "data-phase", re.compile("waiting|uploading"), timeout=60_000
    )
    page.reload()
    page.get_by_test_id("file-input").set_input_files(str(video))
    again = page.get_by_test_id("upload-item").first
    expect(again).to_contain_text("already uploaded", timeout=60_000)
    jobs = page.request.get("/api/jobs?limit=100").json()
    videos = page.request.get("/api/videos").json()
    assert sum(v["original_name"] == video.name for v in videos) == 1
    assert len({j["video_id"] for j in jobs if j["video_id"]}) == len(
        [j for j in jobs if j["video_id"]]
    ), "one localization job per video"


def test_a_dropped_connection_is_retried_without_a_second_copy(page: Page, store_dir: Path) -> None:
    video = next((store_dir / "sessions").glob("*/video.webm"))
    dropped: list[str] = []

    def drop_first_upload(route: Route) -> None:
        if route.request.method == "POST" and not dropped:
            dropped.append(route.request.url)
            route.abort("connectionreset")
        else:
            route.continue_()

    page.route("**/api/videos", drop_first_upload)
    page.goto("/upload")
    page.get_by_test_id("upload-store").select_option("demo")
    page.get_by_test_id("file-input").set_input_files(str(video))
    item = page.get_by_test_id("upload-item").first
    expect(item.get_by_test_id("upload-note")).to_contain_text("retry 1", timeout=10_000)
    expect(item).to_have_attribute("data-phase", re.compile("processing|done|failed"))
    assert dropped, "the first attempt was cut off"
    videos = page.request.get("/api/videos").json()
    assert sum(v["original_name"] == video.name for v in videos) == 1

    # the job can be cancelled from the jobs table; the upload row says so in words
    page.get_by_role("button", name="Cancel").first.click()
    expect(item.get_by_test_id("upload-note")).to_contain_text(
        re.compile("cancelled|failed|ready"), timeout=60_000
    )
