"""Property: for random maps and poses, the reading the sensor gives localizes back (eqs. 5-7)."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from maps.index import BuildingIndex
from maps.model import Building, Floor, Landmark, Reference
from robot_agent.localization import Localizer, normalize_angle, reading_for_pose
from robot_agent.stargazer import format_line, parse_line

coordinate = st.floats(min_value=-500, max_value=500, allow_nan=False)
angle = st.floats(min_value=-720, max_value=720, allow_nan=False)


@st.composite
def buildings(draw) -> Building:
    floor_count = draw(st.integers(min_value=1, max_value=4))
    numbers = draw(
        st.lists(st.integers(-2, 30), min_size=floor_count, max_size=floor_count, unique=True)
    )
    ids = iter(draw(st.lists(st.integers(0, 65535), min_size=40, max_size=40, unique=True)))
    floors = []
    for number in numbers:
        landmarks = [
            Landmark(id=next(ids), x=draw(coordinate), y=draw(coordinate), orientation=draw(angle))
            for _ in range(draw(st.integers(min_value=1, max_value=8)))
        ]
        ref = Reference(x=draw(coordinate), y=draw(coordinate))
        floors.append(Floor(number=number, reference=ref, landmarks=landmarks))
    return Building(name="random", floors=floors)


def _angle_gap(a: float, b: float) -> float:
    return abs(normalize_angle(a - b))


@settings(max_examples=300, deadline=None)
@given(
    building=buildings(),
    pick=st.integers(min_value=0),
    dx=st.floats(-1.5, 1.5),
    dy=st.floats(-1.5, 1.5),
    theta=angle,
)
def test_reading_for_pose_localizes_back(
    building: Building, pick: int, dx: float, dy: float, theta: float
) -> None:
    index = BuildingIndex(building)
    placed = list(index.landmarks.values())[pick % len(index.landmarks)]
    x, y = placed.x + dx, placed.y + dy
    pose = Localizer(index).locate(reading_for_pose(placed, x, y, theta))
    assert pose is not None
    assert pose.floor == placed.floor and pose.landmark == placed.landmark.id
    assert abs(pose.x - x) <= 1e-9 and abs(pose.y - y) <= 1e-9
    assert _angle_gap(pose.theta, theta) <= 1e-9
    assert -180.0 < pose.theta <= 180.0


@settings(max_examples=200, deadline=None)
@given(
    building=buildings(),
    pick=st.integers(min_value=0),
    dx=st.floats(-1.5, 1.5),
    dy=st.floats(-1.5, 1.5),
    theta=angle,
)
def test_serial_text_round_trip_within_rounding(
    building: Building, pick: int, dx: float, dy: float, theta: float
) -> None:
    # format_line writes centimetres and degrees with 2 decimals: 0.005 cm, 0.005 deg.
    index = BuildingIndex(building)
    placed = list(index.landmarks.values())[pick % len(index.landmarks)]
    x, y = placed.x + dx, placed.y + dy
    (reading,) = parse_line(format_line([reading_for_pose(placed, x, y, theta)]))
    pose = Localizer(index).locate(reading)
    assert pose is not None and pose.floor == placed.floor
    assert math.hypot(pose.x - x, pose.y - y) <= 0.00005 * math.sqrt(2) + 1e-9
    assert _angle_gap(pose.theta, theta) <= 0.005 + 1e-9
