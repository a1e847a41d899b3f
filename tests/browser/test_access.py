"""Each role sees only what it may do; a wrong password is answered in words."""

from __future__ import annotations

import pytest
from playwright.sync_api import BrowserContext, expect

from tests.browser.conftest import login, screenshot
from tests.browser.stack import Stack

pytestmark = pytest.mark.browser


def test_login_first_and_wrong_password_in_words(context: BrowserContext, stack: Stack) -> None:
    page = context.new_page()
    page.goto("/dashboard")
    expect(page.get_by_role("button", name="Sign in")).to_be_visible()
    screenshot(page, "login")
    page.get_by_label("User name").fill("manager")
    page.get_by_label("Password").fill("not-the-password")
    page.get_by_role("button", name="Sign in").click()
    expect(page.get_by_role("alert")).to_contain_text("wrong")
    page.get_by_label("Password").fill("demo-manager-pass")
    page.get_by_role("button", name="Sign in").click()
    # back where the visitor wanted to go
    expect(page.get_by_test_id("heatmap")).to_be_visible(timeout=30_000)


def test_roles_shape_the_app(context: BrowserContext, stack: Stack) -> None:
    page = context.new_page()
    login(page, stack.url, "uploader")
    nav = page.get_by_role("navigation", name="Main")
    expect(nav.get_by_role("link", name="Upload")).to_be_visible()
    expect(nav.get_by_role("link", name="Dashboard")).to_have_count(0)
    expect(page.get_by_test_id("dropzone")).to_be_visible()
    # an uploader follows only their own sessions: none yet, though the store has many
    nav.get_by_role("link", name="Sessions").click()
    expect(page.get_by_text("No sessions match.")).to_be_visible()

    page.get_by_role("button", name="Sign out").click()
    login(page, stack.url, "manager")
    page.goto("/dashboard?store_id=demo")
    expect(page.get_by_test_id("heatmap")).to_be_visible(timeout=30_000)
    expect(page.get_by_text("Upload", exact=True)).to_have_count(0)
    expect(page.get_by_test_id("export-dwell-csv")).to_have_count(0)

    page.get_by_role("button", name="Sign out").click()
    login(page, stack.url, "analyst")
    page.goto("/dashboard?store_id=demo")
    expect(page.get_by_test_id("export-dwell-csv").first).to_be_visible(timeout=30_000)


def test_an_ended_session_returns_to_the_login_page(context: BrowserContext, stack: Stack) -> None:
    page = context.new_page()
    login(page, stack.url, "analyst")
    page.goto("/sessions")
    expect(page.get_by_test_id("sessions-table")).to_be_visible()
    context.clear_cookies()  # the server-side session is gone, e.g. after a logout elsewhere
    page.get_by_role("navigation", name="Main").get_by_role("link", name="Dashboard").click()
    expect(page.get_by_text("Your session ended; please sign in again.")).to_be_visible()
    page.get_by_label("User name").fill("analyst")
    page.get_by_label("Password").fill("demo-analyst-pass")
    page.get_by_role("button", name="Sign in").click()
    expect(page.get_by_test_id("heatmap")).to_be_visible(timeout=30_000)
