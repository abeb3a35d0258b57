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
from tests.browser.conftest import login, screenshot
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


# Records notifications instead of showing them (headless Chromium has no notification UI).
NOTIFICATION_STUB = """
window.__notes = [];
window.Notification = class {
  static permission = "granted";
  static requestPermission() { return Promise.resolve("granted"); }
  constructor(title, options) { window.__notes.push([title, options && options.body]); }
};
"""


def test_alert_history_keeps_acknowledged_alerts_and_notifies_new_ones(
    stack: Stack, page: Page
) -> None:
    page.add_init_script(NOTIFICATION_STUB)
    login(page, stack)
    agent = stack.processes["agent-1A"]
    os.kill(agent.pid, signal.SIGSTOP)  # a first alert, acknowledged when it comes back
    try:
        stack.wait_for(lambda: not stack.api("GET", "/robots/1A")["connected"], timeout=15)
    finally:
        os.kill(agent.pid, signal.SIGCONT)
    stack.wait_for(lambda: robots_ready(stack, ["1A"]), timeout=30)
    stack.wait_for(lambda: not stack.api("GET", "/alerts?active=true"), timeout=15)

    page.goto(f"{stack.base_url}/#/alerts")
    history = page.get_by_test_id("alert-history")
    row = history.locator("tr[data-alert-id]").first
    expect(row).to_have_attribute("data-acknowledged", "true")  # kept, not gone
    expect(row).to_have_attribute("data-severity", "warning")
    expect(row).to_contain_text("by system (the robot reconnected)")
    page.get_by_label("Severity").select_option("critical")
    expect(history.locator("tr[data-alert-id]")).to_have_count(0)
    page.get_by_label("Severity").select_option("")
    page.get_by_label("Show").select_option("active")
    expect(history.locator("tr[data-alert-id]")).to_have_count(0)
    page.get_by_label("Show").select_option("all")
    expect(history.locator("tr[data-alert-id]")).to_have_count(1)

    page.get_by_test_id("notify-toggle").click()
    expect(page.get_by_test_id("notify-toggle")).to_have_attribute("aria-pressed", "true")
    os.kill(agent.pid, signal.SIGSTOP)  # a new alert while the page is open
    try:
        expect(history.locator("tr[data-alert-id]")).to_have_count(2, timeout=15_000)
        page.wait_for_function("window.__notes.length > 0", timeout=5_000)
        title, body = page.evaluate("window.__notes[0]")
        assert title == "LabFleet: robot offline" and "robot 1A disconnected" in body
    finally:
        os.kill(agent.pid, signal.SIGCONT)
    screenshot(page, "alert-history")
