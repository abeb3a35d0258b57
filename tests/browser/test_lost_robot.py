"""A robot whose agent freezes: the Robots page says so within seconds, with an alert.

A frozen agent (or a cut cable) closes no TCP connection; before heartbeats the robot
stayed "connected · executing · to_source" for ~35 s and an idle robot raised no alert.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator

import pytest
from playwright.sync_api import Page, expect

from labfleet_cli.stack import Stack
from tests.browser.conftest import login
from tests.integration.conftest import robots_ready

pytestmark = pytest.mark.browser


@pytest.fixture
def stack(tmp_path) -> Iterator[Stack]:
    with Stack(tmp_path / "run") as running:
        running.start_fleet(["1A"], speed=25)
        running.wait_for(lambda: robots_ready(running, ["1A"]), timeout=60)
        yield running


def test_a_frozen_idle_robot_is_shown_lost_with_an_alert_and_comes_back(
    stack: Stack, page: Page
) -> None:
    login(page, stack)
    page.goto(f"{stack.base_url}/#/robots")
    row = page.locator("tr[data-robot-id='1A']")
    expect(row).to_have_attribute("data-connected", "true")
    agent = stack.processes["agent-1A"]
    os.kill(agent.pid, signal.SIGSTOP)
    try:
        # Heartbeat timeout 5 s + a tick: well before the ~35 s of TCP keepalives.
        expect(row).to_have_attribute("data-connected", "false", timeout=15_000)
        expect(row.get_by_test_id("robot-transport")).to_contain_text("unknown")
        expect(row.get_by_test_id("robot-transport")).to_contain_text("last reported idle")
        alert = page.locator("[data-testid=alerts] li[data-kind=robot_offline]")
        expect(alert).to_contain_text("robot 1A disconnected while idle")
        page.get_by_test_id("nav-jobs").click()
        alert.get_by_test_id("alert-robot").click()  # the alert's link opens that robot
        expect(page.get_by_test_id("robot-detail")).to_have_attribute("data-robot-id", "1A")
    finally:
        os.kill(agent.pid, signal.SIGCONT)
    # Woken, the agent finds its socket closed, reconnects; the alert goes.
    expect(row).to_have_attribute("data-connected", "true", timeout=30_000)
    expect(page.locator("[data-testid=alerts] li[data-kind=robot_offline]")).to_have_count(0)
