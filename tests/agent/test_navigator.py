"""Navigator with a fake RMC: unknown landmarks on the path (3.2), multi-ID lines, the stop
token, reversing onto a charger."""

from __future__ import annotations

import asyncio

import pytest

from maps.index import BuildingIndex
from maps.model import Building, Landmark
from robot_agent.localization import Localizer
from robot_agent.navigation import Navigator, Stopped, StopToken, landmarks_along
from robot_agent.protocol import Pose
from tests.agent.fake_rmc import FakeRmc, navigator, settings
from tests.sim.conftest import small_building


def run(coro):
    return asyncio.run(coro)


def without(building: Building, landmark_id: int) -> Building:
    copy = building.model_copy(deep=True)
    for floor in copy.floors:
        floor.landmarks = [lm for lm in floor.landmarks if lm.id != landmark_id]
    return copy


def test_landmarks_along_a_route_come_in_driving_order_within_the_view_radius() -> None:
    localizer = Localizer(BuildingIndex(small_building()))
    # Floor 2: 201 (0,0), 202 (2,0), 203 (4,0), 204 (6,0), 206 (6,2), 205 (12,0).
    assert landmarks_along(localizer, 2, [(4.0, 0.0), (0.0, 0.0)], 1.25) == [203, 202, 201]
    assert landmarks_along(localizer, 2, [(0.0, 0.0), (6.0, 0.0), (6.0, 2.0)], 1.25) == [
        201,
        202,
        203,
        204,
        206,
    ]


def test_a_landmark_missing_from_the_map_is_dead_reckoned_marked_and_reported_once() -> None:
    async def scenario() -> None:
        truth = BuildingIndex(small_building())
        rmc = FakeRmc(truth)  # the ceiling has 202; the robot's map does not
        heard: list[tuple[int, Pose]] = []

        async def unknown(landmark_id: int, pose: Pose) -> None:
            heard.append((landmark_id, pose))

        nav = Navigator(
            rmc,  # type: ignore[arg-type]
            Localizer(BuildingIndex(without(small_building(), 202))),
            settings(),
            on_unknown_landmark=unknown,
        )
        await nav.fix()
        pose = await nav.follow([(2.0, 0.0)], 0.02)
        # Under 202 only: nothing of the map in view, neither candidate (201, 203) fits.
        assert pose.inferred and pose.unknown_landmark == 202
        assert pose.x == pytest.approx(2.0, abs=0.02) and pose.landmark == 201
        await nav.follow([(0.0, 0.0), (2.0, 0.0)], 0.02)
        assert [landmark_id for landmark_id, _ in heard] == [202]  # once per ID and map
        back = await nav.follow([(4.0, 0.0)], 0.02)
        assert not back.inferred and back.landmark == 203 and back.unknown_landmark is None

    run(scenario())


def test_a_misread_id_is_taken_as_the_next_landmark_of_the_route() -> None:
    async def scenario() -> None:
        index = BuildingIndex(small_building())
        rmc = FakeRmc(index, misread={202: 3000})  # 202 comes through with a wrong ID
        heard: list[int] = []

        async def unknown(landmark_id: int, _pose: Pose) -> None:
            heard.append(landmark_id)

        nav = navigator(rmc, on_unknown_landmark=unknown)
        await nav.fix()
        rmc.x = 1.93  # dead reckoning says 1.9 (7 cm of odometry error)
        nav.pose = nav.pose.model_copy(update={"x": 1.9}) if nav.pose else None
        nav.planned = [201, 202, 203]
        nav.last_landmark = 201
        pose = await nav.fix()
        assert pose.landmark == 202 and pose.inferred and pose.unknown_landmark == 3000
        assert pose.x == pytest.approx(1.93, abs=1e-3)  # the reading's, not dead reckoning
        assert heard == [3000]

    run(scenario())


def test_a_multi_id_line_with_the_far_landmark_first_fixes_on_the_near_one() -> None:
    async def scenario() -> None:
        building = small_building()
        building.floors[0].landmarks.append(Landmark(id=207, x=0.9, y=0.5, orientation=90))
        rmc = FakeRmc(BuildingIndex(building), x=0.05, multi_id_far_first=True)
        line = await rmc.stargazer_line()
        assert line.startswith("~^2I207|")
        pose = await navigator(rmc).fix()
        assert pose.landmark == 201 and not pose.inferred
        assert pose.x == pytest.approx(0.05, abs=1e-3)

    run(scenario())


def test_a_requested_stop_ends_a_drive_before_its_next_step_unless_shielded() -> None:
    async def scenario() -> None:
        rmc = FakeRmc(BuildingIndex(small_building()))
        nav = navigator(rmc)
        stop = StopToken()
        stop.request()
        with pytest.raises(Stopped):
            await nav.follow([(2.0, 0.0)], 0.05, stop)
        assert "move" not in rmc.names()
        with stop.shielded():
            await nav.follow([(2.0, 0.0)], 0.05, stop)
        assert rmc.x == pytest.approx(2.0, abs=0.05)
        with pytest.raises(Stopped):
            stop.check()
        stop.clear()
        stop.check()

    run(scenario())


def test_reverse_to_backs_onto_the_point_keeping_the_heading() -> None:
    async def scenario() -> None:
        rmc = FakeRmc(BuildingIndex(small_building()), x=0.6, y=0.03, theta=0.0)
        nav = navigator(rmc)
        pose = await nav.reverse_to(0.0, 0.0, 0.02)
        moves = [args[0] for name, args in rmc.calls if name == "move"]
        assert moves and all(m < 0 for m in moves)  # backwards only
        assert abs(pose.x) < 0.02 and abs(pose.y) < 0.02
        assert abs(rmc.theta) <= 20.0  # small corrections only

    run(scenario())


def test_consecutive_fixes_on_two_landmarks_read_their_true_offset_whatever_the_map() -> None:
    async def scenario() -> None:
        ceiling = small_building()
        moved = next(lm for lm in ceiling.floors[0].landmarks if lm.id == 202)
        moved.y = 0.25  # the ceiling's 202 is 25 cm off the robot's map
        rmc = FakeRmc(BuildingIndex(ceiling), x=0.9, y=0.1, theta=0.0)
        nav = Navigator(rmc, Localizer(BuildingIndex(small_building())), settings())  # type: ignore[arg-type]
        await nav.fix()  # under 201 (0.9 m away; 202 is 1.1 m)
        await nav.move(0.3)  # odometry (0.3, 0): now 202 is the nearest
        await nav.fix()
        (reading,) = nav.survey
        assert (reading.floor, reading.from_id, reading.to_id) == (2, 201, 202)
        assert (reading.dx, reading.dy) == (pytest.approx(2.0), pytest.approx(0.25))
        await nav.move(-1.5)  # back under 201, but 1.5 m driven: too far to trust
        await nav.fix()
        assert len(nav.survey) == 1

    run(scenario())
