"""Layout at tablet and desktop width: nothing a user needs is off screen.

Found by trying the app at 768x1024: the job timeline opened below the whole jobs list,
the Robots table hid Floor, Current job and Last seen past its right edge, and at
1280x800 the editor's measurements table was wider than its panel (Residual off screen).
"""

from __future__ import annotations

import re
from collections.abc import Iterator

import pytest
from playwright.sync_api import Browser, Page, expect

from labfleet_cli.stack import Stack
from tests.browser.conftest import login, screenshot
from tests.integration.conftest import robots_ready

pytestmark = pytest.mark.browser
TABLET = {"width": 768, "height": 1024}


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    with Stack(tmp_path_factory.mktemp("layout") / "run") as running:
        running.start_fleet(["1A"], speed=25)
        running.wait_for(lambda: robots_ready(running, ["1A"]), timeout=60)
        yield running


@pytest.fixture
def tablet(browser: Browser) -> Iterator[Page]:
    context = browser.new_context(viewport=TABLET, locale="en-US")
    page = context.new_page()
    yield page
    context.close()


def _inside_horizontally(page: Page, selector: str) -> list[str]:
    """Texts of the elements matching `selector` whose box ends past the window's width."""
    return page.evaluate(
        """(selector) => [...document.querySelectorAll(selector)]
            .filter((e) => e.getBoundingClientRect().right > window.innerWidth + 1)
            .map((e) => e.textContent.trim())""",
        selector,
    )


def test_the_robots_table_fits_a_tablet(stack: Stack, tablet: Page) -> None:
    login(tablet, stack)
    tablet.goto(f"{stack.base_url}/#/robots")
    expect(tablet.locator("tr[data-robot-id='1A']")).to_be_visible()
    assert _inside_horizontally(tablet, "[data-testid=robots-table] th") == []
    screenshot(tablet, "robots-tablet")


def test_the_job_timeline_opens_in_view_on_a_tablet(stack: Stack, tablet: Page) -> None:
    for _ in range(40):  # a list longer than the screen
        stack.api("POST", "/jobs", {"source": "st_incubator", "destination": "st_storage"})
    login(tablet, stack)
    tablet.goto(f"{stack.base_url}/#/jobs")
    rows = tablet.locator("[data-testid=jobs-table] tbody tr[data-job-id]")
    expect(rows.nth(39)).to_be_attached()
    row = rows.nth(2)  # near the top of a list longer than the screen
    row.get_by_role("button", name=re.compile(r"Show job \d+")).click()
    timeline = tablet.get_by_test_id("job-timeline")
    # Beside the row that opened it: both in view at once, not the timeline far below.
    expect(timeline).to_be_in_viewport()
    expect(row).to_be_in_viewport()
    screenshot(tablet, "jobs-tablet")
    for job in stack.api("GET", "/jobs?status=queued"):
        stack.api("POST", f"/jobs/{job['id']}/cancel")


def test_the_measurements_table_fits_its_panel(stack: Stack, page: Page) -> None:
    login(page, stack)
    page.goto(f"{stack.base_url}/#/map")
    table = page.get_by_test_id("measurements-table")
    expect(table.locator("tbody tr").first).to_be_visible()
    panel = page.evaluate(
        """() => {
            const t = document.querySelector("[data-testid=measurements-table]");
            const p = t.closest(".card");
            return [t.getBoundingClientRect().right, p.getBoundingClientRect().right];
        }"""
    )
    assert panel[0] <= panel[1] + 1, panel


# Every page of the app, by the name its screenshots have in docs/screenshots/.
PAGES = {
    "jobs": "#/jobs",
    "robots": "#/robots",
    "elevators": "#/elevators",
    "live": "#/live",
    "alert-history": "#/alerts",
    "map-editor": "#/map",
    "admin": "#/admin",
}


@pytest.mark.parametrize("name", ["login", *PAGES])
def test_every_page_fits_a_tablet(stack: Stack, tablet: Page, name: str) -> None:
    """Nothing sticks out past the right edge at 768x1024 (no sideways scrolling), and
    the page's screenshot for the user guide is written."""
    if name == "login":
        tablet.goto(stack.base_url + "/")
        expect(tablet.get_by_role("button", name="Log in")).to_be_visible()
    else:
        login(tablet, stack)
        expect(tablet.get_by_test_id("whoami")).to_be_visible()
        tablet.goto(f"{stack.base_url}/{PAGES[name]}")
        expect(tablet.locator("main h1, main h2").first).to_be_visible()
        tablet.wait_for_load_state("networkidle")
    overflow = tablet.evaluate(
        """() => {
            // Inside a box that scrolls or clips on its own is not off screen.
            const clipped = (e) => {
                for (let p = e.parentElement; p && p !== document.body; p = p.parentElement)
                    if (getComputedStyle(p).overflowX !== "visible") return true;
                return false;
            };
            return [...document.querySelectorAll("body *")]
                .filter((e) => e.getClientRects().length
                    && getComputedStyle(e).visibility !== "hidden"
                    && e.getBoundingClientRect().right > window.innerWidth + 1
                    && !clipped(e))
                .map((e) => `${e.tagName.toLowerCase()}.${e.className}`);
        }"""
    )
    assert overflow == [], f"past the right edge of a tablet: {overflow[:8]}"
    width = tablet.evaluate("() => document.documentElement.scrollWidth")
    assert width <= TABLET["width"], f"the {name} page scrolls sideways ({width} px wide)"
    screenshot(tablet, f"tablet-{name}")
