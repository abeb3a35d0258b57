"""The stateful localizer on raw serial lines: multi-ID, dead zones, garbage, inference (3.2)."""

from __future__ import annotations

import pytest

from maps.generate import celisca_building
from maps.index import BuildingIndex
from robot_agent.localization import Localizer, reading_for_pose
from robot_agent.stargazer import Reading, format_line


@pytest.fixture
def index() -> BuildingIndex:
    return BuildingIndex(celisca_building())


def line_at(index: BuildingIndex, landmark_id: int, x: float, y: float, theta: float = 0.0) -> str:
    return format_line([reading_for_pose(index.landmark(landmark_id), x, y, theta)])


def test_plain_line_is_located(index: BuildingIndex) -> None:
    localizer = Localizer(index)
    # landmark 2106 is at floor-2 (8, 0) -> building (18, 5)
    result = localizer.update(line_at(index, 2106, 18.3, 5.2, 45.0))
    assert result.status == "ok"
    assert (result.pose.x, result.pose.y, result.pose.theta) == pytest.approx((18.3, 5.2, 45.0))
    assert result.pose.floor == 2 and not result.pose.inferred


def test_multi_id_line_uses_the_nearest_landmark(index: BuildingIndex) -> None:
    near = reading_for_pose(index.landmark(2106), 18.4, 5.0, 0.0)  # 0.4 m from 2106
    far = reading_for_pose(index.landmark(2107), 18.4, 5.0, 0.0)  # 1.6 m from 2107
    line = format_line([far, near])
    assert line.startswith("~^2I2107|")
    result = Localizer(index).update(line)
    assert result.status == "ok" and result.pose.landmark == 2106
    assert len(result.readings) == 2


def test_multi_id_line_with_one_unknown_uses_the_known(index: BuildingIndex) -> None:
    known = reading_for_pose(index.landmark(2106), 18.4, 5.0, 0.0)
    unknown = Reading(landmark_id=7777, theta=0, x=0.01, y=0.0, z=2.4)
    localizer = Localizer(index)
    result = localizer.update(format_line([unknown, known]))
    assert result.pose.landmark == 2106 and localizer.unknown_ids == 1


def test_dead_zone_and_missing_lines_keep_the_last_pose_marked_inferred(
    index: BuildingIndex,
) -> None:
    localizer = Localizer(index)
    assert localizer.update("~*DeadZone`").pose is None
    localizer.update(line_at(index, 2106, 18.3, 5.2))
    for line in ("~*DeadZone`", "", None):
        result = localizer.update(line)
        assert result.status == "dead_zone"
        assert result.pose.inferred and (result.pose.x, result.pose.y) == pytest.approx((18.3, 5.2))
    assert localizer.dead_zones == 4


@pytest.mark.parametrize(
    "line",
    ["garbage", "~^I12|1|2|3`", "~^Ixx|1|2|3|4`", "~^I12|nan|1|2|3`", "~^3I1|0|0|0|0`", "\x00\xff"],
)
def test_garbage_is_counted_never_raised(index: BuildingIndex, line: str) -> None:
    localizer = Localizer(index)
    result = localizer.update(line)
    assert result.status == "garbage" and result.pose is None and result.detail
    assert localizer.garbage_lines == 1


def test_unknown_id_is_inferred_as_the_next_planned_landmark(index: BuildingIndex) -> None:
    localizer = Localizer(index)
    localizer.update(line_at(index, 2106, 18.0, 5.0))  # under 2106 at (18, 5)
    # Driving east: the next landmark 2107 (building (20, 5), orientation 180) is misread.
    true = reading_for_pose(index.landmark(2107), 20.1, 5.0, 0.0)
    misread = Reading(landmark_id=4095, theta=true.theta, x=true.x, y=true.y, z=true.z)
    result = localizer.update(format_line([misread]), planned_next_landmark=2107)
    assert result.status == "inferred"
    assert result.pose.inferred and result.pose.landmark == 2107
    assert (result.pose.x, result.pose.y) == pytest.approx((20.1, 5.0))
    assert localizer.inferred == 1 and localizer.unknown_ids == 1


def test_unknown_id_without_a_plan_is_the_last_landmark(index: BuildingIndex) -> None:
    localizer = Localizer(index)
    localizer.update(line_at(index, 2106, 18.0, 5.0))
    true = reading_for_pose(index.landmark(2106), 18.2, 5.0, 0.0)
    misread = Reading(landmark_id=4095, theta=true.theta, x=true.x, y=true.y, z=true.z)
    result = localizer.update(format_line([misread]))
    assert result.pose.landmark == 2106 and (result.pose.x, result.pose.y) == pytest.approx(
        (18.2, 5.0)
    )


def test_unknown_id_with_nothing_to_infer_from(index: BuildingIndex) -> None:
    result = Localizer(index).update("~^I4095|+0.00|+1.00|+2.00|240.00`")
    assert result.status == "unknown" and result.pose is None
    assert "4095" in result.detail


def test_cabin_landmark_on_the_hinted_floor(index: BuildingIndex) -> None:
    localizer = Localizer(index)
    line = "~^I1001|+90.00|+0.00|+0.00|130.00`"
    assert localizer.locate(Reading(1001, 0.0, 0.0, 0.0, 1.3)) is None
    for floor in (2, 3):
        result = localizer.update(line, floor_hint=floor)
        assert result.status == "ok"
        assert (result.pose.floor, result.pose.x, result.pose.y) == (floor, 36.5, 5.0)
        assert result.pose.theta == 0.0  # cabin landmark installed at 90
    # Without a hint the last known floor is used.
    assert localizer.update(line).pose.floor == 3


def test_cabin_landmark_round_trip(index: BuildingIndex) -> None:
    placed = index.cabin_landmark(1001, 2)
    reading = reading_for_pose(placed, 36.2, 5.3, 170.0)
    pose = Localizer(index).locate(reading, floor_hint=2)
    assert (pose.x, pose.y, pose.theta, pose.floor) == pytest.approx((36.2, 5.3, 170.0, 2))
    assert index.cabin_landmark(1001, 4) is None
    assert index.cabin_elevator(1001).id == "E1"
