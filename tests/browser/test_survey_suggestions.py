"""The map editor's Suggestions tab: a landmark robots read elsewhere, and using it.

Two robots report the offsets they read between landmarks (the agent's survey_readings);
landmark 2105 reads 25 cm east of the map. The tab names it with its implied position,
"Use this position" moves it in the draft only, and nothing is saved without Save map.
"""

from __future__ import annotations

import json
import random
from collections.abc import Iterator

import pytest
from playwright.sync_api import Page, expect
from websockets.sync.client import connect

from labfleet_cli.stack import Stack
from robot_agent import protocol as p
from tests.browser.conftest import login, screenshot

pytestmark = pytest.mark.browser
PAIRS = [(2103, 2104), (2104, 2105), (2105, 2106), (2106, 2107), (2102, 2103)]
MOVED = {2105: (0.25, 0.0)}


@pytest.fixture
def stack(tmp_path) -> Iterator[Stack]:
    with Stack(tmp_path / "run") as running:
        running.start_server()
        yield running


def _report(stack: Stack, robot_id: str, rng: random.Random) -> None:
    """Speak as a robot: hello, then the offsets read between PAIRS."""
    floor = next(f for f in stack.api("GET", "/map")["building"]["floors"] if f["number"] == 2)
    at = {lm["id"]: (lm["x"], lm["y"]) for lm in floor["landmarks"]}
    for lid, (dx, dy) in MOVED.items():
        at[lid] = (at[lid][0] + dx, at[lid][1] + dy)
    token = stack.add_robot(robot_id)
    with connect(stack.robot_ws_url, additional_headers={"Authorization": f"Bearer {token}"}) as ws:
        ws.send(p.dump(p.Hello(seq=1, robot_id=robot_id)))
        assert json.loads(ws.recv())["type"] == "welcome"
        readings = [
            p.SurveyPair(
                floor=2,
                from_id=a,
                to_id=b,
                dx=at[b][0] - at[a][0] + rng.gauss(0, 0.01),
                dy=at[b][1] - at[a][1] + rng.gauss(0, 0.01),
            )
            for a, b in PAIRS
            for _ in range(8)
        ]
        ws.send(p.dump(p.SurveyReadings(seq=2, map_version=1, readings=readings)))
        ws.send(p.dump(p.State(seq=3, status="idle")))  # a round trip: the readings are in
        stack.wait_for(
            lambda: any(
                r["robot_id"] == robot_id for r in stack.api("GET", "/map/survey/readings")["pairs"]
            ),
            timeout=10,
        )


def test_the_suggestions_tab_names_a_moved_landmark_and_saves_nothing(
    stack: Stack, page: Page
) -> None:
    rng = random.Random(3)
    for robot_id in ("1A", "2B"):
        _report(stack, robot_id, rng)
    login(page, stack)
    page.goto(f"{stack.base_url}/#/map")
    page.get_by_label("Floor", exact=True).select_option("2")
    page.get_by_role("tab", name="Suggestions").click()
    row = page.locator("[data-testid=moved-landmarks] tr[data-landmark-id='2105']")
    expect(row).to_be_visible()
    expect(page.locator("[data-testid=moved-landmarks] tbody tr")).to_have_count(1)
    expect(row).to_contain_text("1A, 2B")
    screenshot(page, "map-suggestions")
    before = stack.api("GET", "/map")["building"]
    row.get_by_role("button", name="Use this position").click()
    expect(page.get_by_test_id("map-base-version")).to_contain_text("unsaved changes")
    assert stack.api("GET", "/map")["building"] == before  # a save decides
    assert [v["version"] for v in stack.api("GET", "/map/versions")] == [1]
