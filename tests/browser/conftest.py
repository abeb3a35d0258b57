"""Browser tests: Debian's headless Chromium driven by Playwright, against the real stack."""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest
from playwright.sync_api import Browser, Page, sync_playwright

from labfleet_cli.stack import Stack

CHROMIUM = os.environ.get("LABFLEET_CHROMIUM", "/usr/bin/chromium")
SCREENSHOTS = Path(__file__).resolve().parents[2] / "docs" / "screenshots"
FRONTEND_DIST = Path(__file__).resolve().parents[2] / "frontend" / "dist"

# Chromium must not phone home: the lab network is closed (and so is this one).
CHROMIUM_ARGS = [
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
]


# Module scope: Playwright's sync API keeps an event loop running while it is open, which
# would break later tests that call asyncio.run().
@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    if not shutil.which(CHROMIUM) and not Path(CHROMIUM).exists():
        pytest.fail(f"Debian's chromium is required at {CHROMIUM} (make test installs it)")
    if not (FRONTEND_DIST / "index.html").exists():
        pytest.fail("the web app is not built (make install builds frontend/dist)")
    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield b
        b.close()


@pytest.fixture
def page(browser: Browser) -> Iterator[Page]:
    # English whatever the machine's language (tests/browser/test_german.py covers German).
    context = browser.new_context(viewport={"width": 1280, "height": 800}, locale="en-US")
    pg = context.new_page()
    yield pg
    context.close()


def screenshot(page: Page, name: str) -> None:
    """Write docs/screenshots/<name>.png at 1280x800 for the user guide."""
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SCREENSHOTS / f"{name}.png"))


def login(page: Page, stack: Stack, username: str = "admin", password: str | None = None) -> None:
    page.goto(stack.base_url + "/")
    page.get_by_label("Username").fill(username)
    page.get_by_label("Password").fill(password or stack.admin_password)
    page.get_by_role("button", name="Log in").click()
