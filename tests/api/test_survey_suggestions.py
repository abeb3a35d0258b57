"""GET /map/survey/suggestions: what the robots' readings say about the map (issue 21)."""

from __future__ import annotations

import random

import pytest

from maps.io import load_building
from robot_agent import protocol as p
from tests.conftest import SAMPLE_MAP
from tests.factories import FakeRobot, create_robot, eventually, login, user_headers

PAIRS = [(2103, 2104), (2104, 2105), (2105, 2106), (2106, 2107), (2102, 2103)]


def _offsets(moved: dict[int, tuple[float, float]]) -> dict[tuple[int, int], tuple[float, float]]:
    """True ceiling offsets of PAIRS on floor 2, with landmarks in `moved` displaced."""
    floor = next(f for f in load_building(SAMPLE_MAP).floors if f.number == 2)
    at = {lm.id: (lm.x, lm.y) for lm in floor.landmarks}
    for lid, (dx, dy) in moved.items():
        at[lid] = (at[lid][0] + dx, at[lid][1] + dy)
    return {(a, b): (at[b][0] - at[a][0], at[b][1] - at[a][1]) for a, b in PAIRS}


def _report(client, moved: dict[int, tuple[float, float]]) -> None:
    rng = random.Random(7)
    truth = _offsets(moved)
    for robot_id in ("1A", "2B"):
        robot = FakeRobot(client, robot_id, create_robot(client, robot_id))
        robot.connect()
        readings = [
            p.SurveyPair(
                floor=2, from_id=a, to_id=b, dx=dx + rng.gauss(0, 0.01), dy=dy + rng.gauss(0, 0.01)
            )
            for (a, b), (dx, dy) in truth.items()
            for _ in range(8)
        ]
        robot.send(p.SurveyReadings(seq=0, map_version=1, readings=readings))
        robot.close()


@pytest.fixture
def editor(client) -> dict[str, str]:
    return user_headers(client, "map_editor")


def test_a_moved_landmark_is_named_with_its_new_position(client, editor) -> None:
    _report(client, {2105: (0.25, 0.0)})
    url = "/api/v1/map/survey/suggestions"
    found = eventually(lambda: client.get(url, headers=editor).json()["moved"])
    [moved] = found
    assert moved["landmark_id"] == 2105 and moved["floor"] == 2
    assert moved["x"] - moved["map_x"] == pytest.approx(0.25, abs=0.03)
    assert moved["robots"] == ["1A", "2B"] and moved["n"] >= 10
    body = client.get(url, headers=editor).json()
    assert body["map_version"] == 1 and body["offsets"] == []  # the move explains them all
    assert client.get("/api/v1/map", headers=editor).json()["version"] == 1  # nothing saved


def test_an_unmoved_building_gets_no_suggestion(client, editor) -> None:
    _report(client, {})
    url = "/api/v1/map/survey/suggestions"
    eventually(lambda: client.get("/api/v1/map/survey/readings", headers=editor).json()["pairs"])
    assert client.get(url, headers=editor).json() == {"map_version": 1, "moved": [], "offsets": []}
    viewer = user_headers(client, "viewer", "vic")
    assert client.get(url, headers=viewer).status_code == 403
    assert client.get(url + "?threshold_m=0", headers=login(client)).status_code == 422
