"""A robot's view rendered for the events stream is exactly its API view; its soft state is
written in parts."""

from __future__ import annotations

from datetime import UTC, datetime

import pytest

from backend.fleet.robots import RobotLive, Roster
from backend.fleet.store import Store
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


def test_soft_state_is_written_in_parts_that_cover_every_robot_once() -> None:
    store = Store("sqlite://")  # records only: nothing is written here
    roster = Roster(store)
    for n in range(25):
        robot = roster.live[f"r{n}"] = RobotLive(id=f"r{n}")
        robot.dirty = n != 7  # one robot reported nothing new
    written = [roster.flush(lambda robot_id: None, part, 10) for part in range(10)]
    assert sum(written) == 24 and max(written) <= 3
    recorded = store._batch.updates["robots"]  # what the next batch writes, by robot id
    assert sorted(recorded) == sorted(f"r{n}" for n in range(25) if n != 7)
    assert roster.flush(lambda robot_id: None, 0, 1) == 0  # nothing changed since
