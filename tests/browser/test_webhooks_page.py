"""Admin > Webhooks in the web app: subscribe (the secret shown once), test, delivery log."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from playwright.sync_api import Page, expect

from labfleet_cli.stack import Stack
from tests.browser.conftest import login


@pytest.fixture
def stack(tmp_path) -> Iterator[Stack]:
    with Stack(tmp_path / "run") as running:
        running.start_server()
        yield running


def test_an_admin_subscribes_a_webhook_and_sends_a_test_event(stack: Stack, page: Page) -> None:
    login(page, stack)
    expect(page.get_by_role("button", name="Log out")).to_be_visible()
    page.goto(f"{stack.base_url}/#/admin")
    page.get_by_label("Receiver URL").fill("https://lims.example.org/labfleet")
    page.get_by_label("alert.raised").check()
    page.get_by_label("Only external refs starting with (optional)").fill("ORDER-")
    page.get_by_role("button", name="Create webhook").click()
    secret = page.get_by_test_id("webhook-secret")
    expect(secret).to_contain_text("whsec_")
    [hook] = stack.api("GET", "/webhooks")
    assert hook["url"] == "https://lims.example.org/labfleet"
    assert "alert.raised" in hook["events"] and "job.delivered" in hook["events"]
    assert hook["external_ref_prefix"] == "ORDER-"
    page.get_by_role("button", name="Done").click()
    expect(page.get_by_test_id("webhook-secret")).to_have_count(0)  # shown once

    row = page.locator(f"[data-testid=webhooks-table] tr[data-webhook-id='{hook['id']}']")
    expect(row).to_contain_text("refs ORDER-")
    row.get_by_role("button", name="Send test").click()
    expect(page.get_by_role("status").filter(has_text="Test event queued.")).to_be_visible()
    row.get_by_role("button", name="Deliveries").click()
    expect(page.get_by_test_id("webhook-deliveries")).to_contain_text("webhook.test")

    page.get_by_label("Receiver URL").fill("ftp://lims.example.org/x")
    page.get_by_role("button", name="Create webhook").click()
    expect(page.get_by_role("status").filter(has_text="http or https")).to_be_visible()
