"""The 2D plan (issue 19 item 4): robots at neighbouring chargers keep apart labels, and plan
elements are reached with Tab, named, ringed when focused, and chosen with Enter.

Two robots speak to the server as agents do (hello, then a state with a pose): 1A on
charger 2B, 2B 0.8 m beside it, where one label drawn under each would cover the other.
"""

from __future__ import annotations

import contextlib
import json
import re
from collections.abc import Iterator

import pytest
from playwright.sync_api import Page, expect
from websockets.sync.client import connect

from labfleet_cli.stack import Stack
from robot_agent import protocol as p
from tests.browser.conftest import login, screenshot

pytestmark = pytest.mark.browser
AT = {"1A": (3.0, 1.5), "2B": (3.8, 1.5)}  # floor 2, floor frame: charger 2B and beside it


@pytest.fixture
def stack(tmp_path) -> Iterator[Stack]:
    with Stack(tmp_path / "run") as running:
        running.start_server()
        yield running


@contextlib.contextmanager
def robots_on_floor_2(stack: Stack) -> Iterator[None]:
    floor = next(f for f in stack.api("GET", "/map")["building"]["floors"] if f["number"] == 2)
    ref = floor["reference"]
    with contextlib.ExitStack() as sockets:
        for robot_id, (x, y) in AT.items():
            token = stack.add_robot(robot_id)
            ws = sockets.enter_context(
                connect(stack.robot_ws_url, additional_headers={"Authorization": f"Bearer {token}"})
            )
            ws.send(p.dump(p.Hello(seq=1, robot_id=robot_id)))
            assert json.loads(ws.recv())["type"] == "welcome"
            pose = p.Pose(x=x + ref["x"], y=y + ref["y"], theta=90.0, floor=2)
            battery = p.Battery(name="main", percent=87.0)
            ws.send(p.dump(p.State(seq=2, status="idle", pose=pose, batteries=[battery])))
        yield


def test_labels_apart_and_elements_by_keyboard(stack: Stack, page: Page) -> None:
    with robots_on_floor_2(stack):
        login(page, stack)
        page.goto(f"{stack.base_url}/#/map")
        page.get_by_label("Floor", exact=True).select_option("2")
        plan = page.get_by_test_id("floor-plan")
        labels = [plan.locator(f"g[data-robot-id='{r}'] [data-testid=robot-label]") for r in AT]
        for label in labels:
            expect(label).to_be_visible(timeout=30_000)
        a, b = (label.bounding_box() for label in labels)
        assert a and b
        apart = (
            a["x"] + a["width"] <= b["x"]
            or b["x"] + b["width"] <= a["x"]
            or a["y"] + a["height"] <= b["y"]
            or b["y"] + b["height"] <= a["y"]
        )
        assert apart, f"the labels of 1A and 2B overlap: {a} {b}"

        # Robots are reached with Tab and named with battery.
        robot = plan.get_by_role("img", name=re.compile(r"^robot 1A 87% battery"))
        expect(robot).to_have_attribute("tabindex", "0")

        # Tab from the floor select to station Sample prep; Enter opens it as a click does.
        page.get_by_label("Floor", exact=True).focus()
        station = plan.get_by_role("button", name="station Sample prep")
        for _ in range(400):
            page.keyboard.press("Tab")
            if station.evaluate("el => el === document.activeElement"):
                break
        else:
            pytest.fail("Tab never reached station Sample prep on the plan")
        ring = station.evaluate("el => getComputedStyle(el).outlineStyle")
        assert ring != "none", "a focused plan element shows a ring"
        screenshot(page, "map-plan-keyboard")
        page.keyboard.press("Enter")
        expect(page.get_by_role("tab", name=re.compile("^Stations"))).to_have_attribute(
            "aria-selected", "true"
        )
        expect(
            page.locator("[data-testid=station-table] tr[data-id='st_sample_prep']")
        ).to_have_class(re.compile("selected"))
