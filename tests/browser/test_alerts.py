"""An alert for a failed job appears on every page and can be acknowledged."""

from __future__ import annotations

import re
from collections.abc import Iterator

import pytest
from playwright.sync_api import Page, expect

from labfleet_cli.stack import Stack
from tests.browser.conftest import login, screenshot
from tests.integration.conftest import job_done, robots_ready

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    with Stack(tmp_path_factory.mktemp("alerts") / "run") as running:
        running.start_fleet(["1A"], speed=25, sim_extra=["--fail-arm", "1.0"])
        running.wait_for(lambda: robots_ready(running, ["1A"]), timeout=60)
        yield running


def test_alert_for_failed_job_can_be_acknowledged(stack: Stack, page: Page) -> None:
    login(page, stack)
    expect(page.get_by_role("button", name="Log out")).to_be_visible()
    page.goto(stack.base_url + "/#/robots")
    expect(page.locator("[data-testid=connection][data-state=open]")).to_be_attached()

    job = stack.api("POST", "/jobs", {"source": "st_sample_prep", "destination": "st_centrifuge"})
    done = stack.wait_for(lambda: job_done(stack, job["id"]), timeout=90)
    assert done["status"] == "failed"
    assert "arm" in (done.get("reason") or "")

    # The alert arrives over the events stream, on whatever page is open.
    alert = page.locator("li[data-alert-id][data-kind=job_failed]").filter(
        has_text=f"job {job['id']}"
    )
    expect(alert).to_be_visible(timeout=30_000)
    alert_id = alert.get_attribute("data-alert-id")
    expect(alert.get_by_test_id("alert-time")).to_have_attribute("datetime", re.compile(r"\d{4}-"))
    expect(alert.get_by_test_id("alert-robot")).to_have_text("robot 1A")
    expect(alert).not_to_contain_text("arm_failure arm_failure")
    # One alert for the failure: the robot's problem report became it.
    job_alerts = [a for a in stack.api("GET", "/alerts?active=true") if a["job_id"] == job["id"]]
    assert [a["kind"] for a in job_alerts] == ["job_failed"], job_alerts
    expect(page.locator(f"li[data-alert-id]:has-text('job {job['id']}')")).to_have_count(1)
    page.get_by_test_id("nav-jobs").click()
    expect(alert).to_be_visible()
    expect(page.get_by_test_id("jobs-table")).to_contain_text("Sample prep")  # stations loaded
    screenshot(page, "alerts")

    page.get_by_role("button", name=f"Acknowledge alert {alert_id}").click()
    expect(page.locator(f"li[data-alert-id='{alert_id}']")).to_have_count(0)
    active = stack.api("GET", "/alerts?active=true")
    assert all(str(a["id"]) != alert_id for a in active)
    page.reload()
    expect(page.locator("[data-testid=connection][data-state=open]")).to_be_attached()
    expect(page.get_by_test_id("jobs-table")).to_be_visible()
    expect(page.locator(f"li[data-alert-id='{alert_id}']")).to_have_count(0)
