"""Hand-worked values for eqs. 2-7 (paper 3.1-3.2, Algorithm 1)."""

from __future__ import annotations

import math

import pytest

from maps.index import BuildingIndex
from maps.model import Building, Floor, Landmark, Measurement, Reference
from maps.survey import solve_survey
from robot_agent.localization import Localizer, normalize_angle, pose_from_reading
from robot_agent.stargazer import Reading

# One reading, x_SG = 0.30 m, y_SG = 0.10 m, theta_SG = 30 deg, under landmark 7 at floor
# position (2, 1) on a floor whose reference (eq. 4) is (10, 5).
READING = Reading(landmark_id=7, theta=30.0, x=0.30, y=0.10, z=2.4)


def _placed(orientation: float):
    floor = Floor(
        number=1,
        reference=Reference(x=10.0, y=5.0),
        landmarks=[Landmark(id=7, x=2.0, y=1.0, orientation=orientation)],
    )
    return BuildingIndex(Building(name="t", floors=[floor])).landmark(7)


@pytest.mark.parametrize(
    ("theta_r", "x_sgo", "y_sgo", "theta_g"),
    [
        (0.0, 0.30, 0.10, 30.0),  # eq. 5: x, y, theta
        (90.0, 0.10, -0.30, -60.0),  # y, -x, theta - 90
        (180.0, -0.30, -0.10, -150.0),  # -x, -y, theta - 180
        (-90.0, -0.10, 0.30, 120.0),  # -y, x, theta + 90
        # any angle: x cos + y sin, -x sin + y cos; 0.3 cos30 + 0.1 sin30, -0.3 sin30 + 0.1 cos30
        (30.0, 0.3 * math.sqrt(3) / 2 + 0.05, -0.15 + 0.05 * math.sqrt(3), 0.0),
    ],
)
def test_equations_5_to_7(theta_r: float, x_sgo: float, y_sgo: float, theta_g: float) -> None:
    pose = pose_from_reading(_placed(theta_r), READING)
    assert pose.x == pytest.approx(x_sgo + 2.0 + 10.0, abs=1e-12)  # eq. 6
    assert pose.y == pytest.approx(y_sgo + 1.0 + 5.0, abs=1e-12)  # eq. 7
    assert pose.theta == pytest.approx(theta_g, abs=1e-12)
    assert (pose.floor, pose.landmark, pose.inferred) == (1, 7, False)


def test_normalize_angle_range() -> None:
    assert normalize_angle(180.0) == 180.0
    assert normalize_angle(-180.0) == 180.0
    assert normalize_angle(270.0) == -90.0
    assert normalize_angle(-450.0) == -90.0
    assert normalize_angle(720.5) == pytest.approx(0.5)


def test_equations_2_to_4_on_a_two_floor_map() -> None:
    # Floor 2: chain 21 -> 22 -> 23 from origin 21 (eq. 2); floor 3: 31 -> 32.
    f2 = solve_survey(
        {21: 0.0, 22: 90.0, 23: 180.0},
        [
            Measurement(from_id=21, to_id=22, dx=2.0, dy=0.0),
            Measurement(from_id=22, to_id=23, dx=1.5, dy=-0.5),
        ],
        21,
    )
    f3 = solve_survey({31: -90.0, 32: 0.0}, [Measurement(from_id=31, to_id=32, dx=0, dy=2)], 31)
    assert f2.positions == {21: (0.0, 0.0), 22: (2.0, 0.0), 23: (3.5, -0.5)}
    assert f3.positions == {31: (0.0, 0.0), 32: (0.0, 2.0)}
    building = Building(
        name="two floors",
        floors=[
            Floor(number=2, reference=Reference(x=0.0, y=0.0), landmarks=f2.landmarks()),
            Floor(number=3, reference=Reference(x=4.0, y=-3.0), landmarks=f3.landmarks()),
        ],
    )
    localizer = Localizer(BuildingIndex(building))
    # Algorithm 1: the ID gives the floor; eq. 4: floor 3's reference shifts its frame.
    under_23 = localizer.locate(Reading(23, theta=0.0, x=0.2, y=0.0, z=2.4))
    assert (under_23.floor, under_23.x, under_23.y, under_23.theta) == pytest.approx(
        (2, 3.5 - 0.2, -0.5, -180.0 + 360.0)
    )
    under_32 = localizer.locate(Reading(32, theta=10.0, x=0.1, y=-0.2, z=2.4))
    assert (under_32.floor, under_32.x, under_32.y, under_32.theta) == pytest.approx(
        (3, 0.1 + 0.0 + 4.0, -0.2 + 2.0 - 3.0, 10.0)
    )
    under_31 = localizer.locate(Reading(31, theta=0.0, x=0.1, y=0.0, z=2.4))
    # theta_R = -90: x_SGO = -y = 0, y_SGO = x = 0.1, theta_G = 0 + 90
    assert (under_31.x, under_31.y, under_31.theta) == pytest.approx((4.0, -2.9, 90.0))
