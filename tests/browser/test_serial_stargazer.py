"""The real agent process reading its StarGazer from a serial port (`labfleet agent
--stargazer`), unplugged and plugged back: the server and the Robots page show it.

The simulated robot's RMC sends only garbage StarGazer lines (`--garbage-rate 1`): the pose
the robot reports can only come from the pseudo-terminal the test writes its readings into.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from playwright.sync_api import Page, expect

from labfleet_cli.stack import Stack
from maps.index import BuildingIndex
from maps.io import default_building_path, load_building
from tests.browser.conftest import login
from tests.integration.conftest import robots_ready
from tests.serial_cable import SensorOnTheCable, SerialCable

pytestmark = pytest.mark.browser


def test_the_robots_page_shows_the_serial_stargazer_unplugged_and_back(
    tmp_path: Path, page: Page
) -> None:
    building_index = BuildingIndex(load_building(default_building_path()))
    with Stack(tmp_path / "run") as stack, SerialCable(tmp_path / "stargazer") as cable:
        stack.start_server()
        stack.start_sim(["1A"], speed=25, extra=["--garbage-rate", "1"])
        sim = stack.sim_robots["1A"]
        cable.plug()
        with SensorOnTheCable(cable, sim.port, building_index):
            stack.start_agent("1A", ["--stargazer", str(cable.path), "--stargazer-baud", "9600"])

            def localized_by_serial() -> dict | None:
                if not robots_ready(stack, ["1A"]):
                    return None
                robot = stack.api("GET", "/robots/1A")
                return robot if robot["stargazer"] == "connected" and robot["pose"] else None

            robot = stack.wait_for(localized_by_serial, timeout=60)
            charger = building_index.station_node(sim.charger)
            assert charger is not None
            pose = robot["pose"]
            assert not pose["inferred"] and pose["floor"] == charger.floor
            assert math.dist((pose["x"], pose["y"]), (charger.x, charger.y)) < 0.1

            login(page, stack)
            page.goto(f"{stack.base_url}/#/robots")
            row = page.locator("tr[data-robot-id='1A']")
            expect(row).to_have_attribute("data-connected", "true")
            expect(row.get_by_test_id("robot-stargazer")).to_have_count(0)

            cable.unplug()
            warning = row.get_by_test_id("robot-stargazer")
            expect(warning).to_have_text("· StarGazer disconnected", timeout=20_000)
            assert stack.api("GET", "/robots/1A")["stargazer"] == "disconnected"
            row.get_by_role("button", name="Show robot 1A").click()
            link = page.get_by_test_id("robot-stargazer-link")
            expect(link).to_contain_text("serial port: disconnected")

            cable.plug()  # a new pty behind the same path; the agent was not restarted
            expect(warning).to_have_count(0, timeout=20_000)
            expect(link).to_have_text("serial port: connected")
            assert stack.api("GET", "/robots/1A")["stargazer"] == "connected"
            assert "agent-1A" in stack.processes and stack.processes["agent-1A"].poll() is None
