"""A robot's view rendered for the events stream is exactly its API view."""

from __future__ import annotations

from datetime import UTC, datetime

import pytest

from backend.fleet.robots import RobotLive
from backend.states import RobotStatus
from robot_agent import protocol as p


@pytest.mark.parametrize(
    "robot",
    [
        RobotLive(id="1A"),  # nothing known yet: nulls and defaults
        RobotLive(
            id="2B",
            name="Two B",
            ip="10.0.0.2",
            connected=True,
            status=RobotStatus.executing,
            batteries=[p.Battery(name="main", percent=81.5), p.Battery(name="aux", percent=77)],
            pose=p.Pose(x=12.34, y=5.0, theta=-90.0, floor=3, landmark=311, inferred=True),
            phase="to_destination",
            map_version=4,
            charger="ch_2b",
            last_seen=datetime(2026, 12, 22, 6, 30, 1, 123456, tzinfo=UTC),
            payload=p.Payload(job_id=17, station="st_sample_prep"),
            elevator="E1",
        ),
    ],
)
def test_view_json_is_the_views_json(robot: RobotLive) -> None:
    for job, lease in [(None, None), (17, "E1")]:
        assert robot.view_json(job, lease) == robot.view(job, lease).model_dump_json()
