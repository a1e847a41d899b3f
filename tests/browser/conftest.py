"""Browser fixtures: one real stack (API + worker on a temp data dir) and headless Chromium."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest
from playwright.sync_api import (
    Browser,
    BrowserContext,
    Page,
    Playwright,
    ViewportSize,
    sync_playwright,
)

from backend.loadtest.first_paint import CHROMIUM, CHROMIUM_ARGS
from tests.browser.stack import (
    Stack,
    demo_model_dir,
    demo_store_dir,
    free_port,
    prepare_data_dir,
    register_model,
)
from tests.conftest import REPO

SHOTS = REPO / "test-artifacts" / "screenshots"
DESKTOP = ViewportSize(width=1280, height=800)
TABLET = ViewportSize(width=820, height=1180)
ACCOUNTS = {
    "admin": "demo-admin-pass",
    "manager": "demo-manager-pass",
    "analyst": "demo-analyst-pass",
    "uploader": "demo-uploader-pass",
}


@pytest.fixture(scope="session")
def store_dir() -> Path:
    return demo_store_dir()


@pytest.fixture(scope="session")
def model_dir(store_dir: Path) -> Path | None:
    # EGOCART_BROWSER_MODEL=none runs the stories that need no trained model (dashboard, roles,
    # setup) without training one first; the upload and session stories need it.
    if os.environ.get("EGOCART_BROWSER_MODEL") == "none":
        return None
    return demo_model_dir(store_dir)


@pytest.fixture(scope="session")
def stack(
    tmp_path_factory: pytest.TempPathFactory, store_dir: Path, model_dir: Path | None
) -> Iterator[Stack]:
    if not (REPO / "frontend" / "dist" / "index.html").is_file():
        pytest.fail("the web app is not built: run `make frontend` first")
    settings = prepare_data_dir(
        tmp_path_factory.mktemp("browser") / "data", store_dir, simulated=60
    )
    if model_dir is not None:
        register_model(settings, model_dir)
    s = Stack(settings=settings, port=free_port())
    s.start()
    try:
        yield s
    finally:
        s.stop()


@pytest.fixture(scope="session")
def playwright_() -> Iterator[Playwright]:
    with sync_playwright() as p:
        yield p


@pytest.fixture(scope="session")
def browser(playwright_: Playwright) -> Iterator[Browser]:
    b = playwright_.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
    yield b
    b.close()


def login(page: Page, base: str, username: str) -> None:
    page.goto(f"{base}/login")
    page.get_by_label("User name").fill(username)
    page.get_by_label("Password").fill(ACCOUNTS[username])
    page.get_by_role("button", name="Sign in").click()
    page.get_by_role("navigation", name="Main").wait_for()


@pytest.fixture
def context(browser: Browser, stack: Stack) -> Iterator[BrowserContext]:
    ctx = browser.new_context(viewport=DESKTOP, accept_downloads=True, base_url=stack.url)
    ctx.set_default_timeout(20_000)
    yield ctx
    ctx.close()


@pytest.fixture
def page(context: BrowserContext, stack: Stack) -> Iterator[Page]:
    """A page signed in as the admin, who may see and do everything."""
    pg = context.new_page()
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    login(pg, stack.url, "admin")
    yield pg
    assert not errors, f"JavaScript errors on the page: {errors}"


def csrf_headers(page: Page) -> dict[str, str]:
    """The header a signed-in page's own API writes carry (the CSRF cookie's value)."""
    csrf = next(c["value"] for c in page.context.cookies() if c["name"] == "egocart_csrf")
    return {"X-CSRF-Token": csrf}


def screenshot(page: Page, name: str) -> Path:
    """Save a screenshot as a test artefact (docs/images/screenshots holds the current set)."""
    SHOTS.mkdir(parents=True, exist_ok=True)
    path = SHOTS / f"{name}.png"
    page.screenshot(path=str(path))
    return path
