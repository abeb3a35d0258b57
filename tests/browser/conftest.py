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
    context = browser.new_context(viewport={"width": 1280, "height": 800})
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


def start_fleet(
    stack: Stack, robots: list[str], speed: float, sim_extra: list[str] | None = None
) -> None:
    """`stack.start_fleet`, but each agent is told where the simulator's door and elevator
    controllers listen (`--controller ID=host:port`); without it an agent takes the map's
    placeholder address for "no controller", never opens door D2 and is blocked there.
    """
    if "server" not in stack.processes:
        stack.start_server()
    stack.start_sim(robots, speed, extra=sim_extra)
    controllers = [
        arg
        for element_id, port in stack.sim_controllers.items()
        for arg in ("--controller", f"{element_id}=127.0.0.1:{port}")
    ]
    for robot_id in robots:
        robot = stack.sim_robots[robot_id]
        token = stack.robot_tokens.get(robot_id) or stack.add_robot(robot_id, robot.charger)
        stack._spawn(
            f"agent-{robot_id}",
            [
                "agent",
                *("--robot-id", robot_id, "--server", stack.robot_ws_url, "--token", token),
                *("--rmc", f"127.0.0.1:{robot.port}", "--charger", robot.charger),
                *controllers,
            ],
            env={"LABFLEET_AGENT_STATE_INTERVAL_S": "0.2"},
        )
