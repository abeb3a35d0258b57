"""The built web app and the live 3D view work under the server's Content-Security-Policy.

Every page of the app is opened (and the live view's frame) while every console message
and page error is collected: a script, style, websocket or frame the policy blocks shows
up as a "Content Security Policy" console error.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from playwright.sync_api import ConsoleMessage, Page, expect

from labfleet_cli.stack import Stack
from tests.browser.conftest import login

pytestmark = pytest.mark.browser

PAGES = ["jobs", "robots", "live", "map", "alerts", "admin"]


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    with Stack(tmp_path_factory.mktemp("csp") / "run") as running:
        running.start_server()
        yield running


def test_every_page_and_the_live_view_run_under_the_policy(stack: Stack, page: Page) -> None:
    blocked: list[str] = []

    def on_console(message: ConsoleMessage) -> None:
        if "Content Security Policy" in message.text or "Content-Security-Policy" in message.text:
            blocked.append(message.text)

    page.on("console", on_console)
    page.on("pageerror", lambda error: blocked.append(f"page error: {error}"))
    response = page.goto(stack.base_url + "/")
    assert response is not None
    assert "script-src 'self';" in response.headers["content-security-policy"]
    assert response.headers["x-frame-options"] == "SAMEORIGIN"
    assert response.headers["x-content-type-options"] == "nosniff"
    login(page, stack)
    expect(page.get_by_role("button", name="Log out")).to_be_visible()
    for route in PAGES:
        page.goto(f"{stack.base_url}/#/{route}")
        expect(page.locator("[data-testid=connection][data-state=open]")).to_be_attached()
        page.wait_for_timeout(500)
    page.goto(f"{stack.base_url}/#/live")
    viser = page.frame_locator("[data-testid=viser-frame]")
    expect(viser.locator("canvas").first).to_be_attached(timeout=30_000)
    page.wait_for_timeout(1000)
    assert blocked == []
