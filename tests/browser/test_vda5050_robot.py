"""The Robots page shows a VDA 5050 vehicle's identity and the factsheet it sent (issue 22)."""

from __future__ import annotations

from pathlib import Path

from playwright.sync_api import Page, expect

from labfleet_cli.stack import Stack
from tests.browser.conftest import login
from tests.integration.conftest import robots_ready
from tests.mqtt import BROKER_URL, unique_interface


def test_the_robot_detail_shows_the_vehicle_and_its_factsheet(tmp_path: Path, page: Page) -> None:
    interface = unique_interface()
    with Stack(tmp_path / "run") as stack:
        stack.env.update(
            {"LABFLEET_VDA5050_BROKER_URL": BROKER_URL, "LABFLEET_VDA5050_INTERFACE": interface}
        )
        # 1A's agent is never started: only the vehicle runs.
        stack.start_sim(["1A"], extra=["--vda5050", "V1", "--vda5050-interface", interface])
        stack.start_server()
        stack.add_vda5050_vehicle("V1")
        stack.wait_for(lambda: robots_ready(stack, ["V1"]), timeout=60)
        stack.wait_for(lambda: stack.api("GET", "/robots/V1")["factsheet"], timeout=30)
        login(page, stack)
        expect(page.get_by_role("button", name="Log out")).to_be_visible()
        page.goto(f"{stack.base_url}/#/robots/V1")
        row = page.locator("tr[data-robot-id='V1']")
        expect(row).to_have_attribute("data-connected", "true")
        detail = page.get_by_test_id("robot-detail")
        expect(detail).to_have_attribute("data-robot-id", "V1")
        expect(page.get_by_test_id("robot-kind")).to_have_text(
            f"VDA 5050 vehicle SimVendor/V1 on {interface}"
        )
        factsheet = page.get_by_test_id("robot-factsheet")
        expect(factsheet).to_contain_text("LabFleet simulated vehicle · DIFF · 1 m/s")
        expect(factsheet).to_contain_text("actions: pick, drop, cancelOrder")
