"""What a real robot under a real StarGazer array meets (issue 21), in the simulator.

Each test runs a simulated world, the real agent (its loops, its RMC client over TCP) and a
small RRC (tests/sim/fake_rrc.py): a landmark the map lacks, a multi-ID line listing the far
landmark first, doors that open late or never, a charger without current, a button seen
too near for the depth sensor.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import re
from collections.abc import AsyncIterator

from maps.model import Building, Landmark, Station
from robot_agent import protocol as p
from robot_agent.agent import RobotAgent
from robot_agent.settings import AgentSettings
from robot_agent.sim.world import World
from tests.sim.conftest import HOST, running_world, small_building
from tests.sim.fake_rrc import FakeRrc, fake_rrc


def run(coro):
    return asyncio.run(coro)


@contextlib.asynccontextmanager
async def running_agent(
    rrc: FakeRrc, info: dict, robot: str = "1A", **settings: object
) -> AsyncIterator[RobotAgent]:
    """The agent of `robot` with every controller of the world given to it (and `settings`)."""
    controllers = {e: f"{HOST}:{v['port']}" for e, v in info["elevators"].items()}
    controllers |= {d: f"{HOST}:{v['port']}" for d, v in info["doors"].items() if v["port"]}
    options = dict(
        robot_id=robot,
        server_url=rrc.url,
        token="test",
        rmc_port=info["robots"][robot]["port"],
        charger="ch_2a",
        controllers=controllers,
        state_interval_s=0.05,
        reconnect_max_s=0.5,
    )
    agent = RobotAgent(AgentSettings(**(options | settings)))
    task = asyncio.create_task(agent.run())
    try:
        yield agent
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task


@contextlib.asynccontextmanager
async def scene(
    building: Building, robot_map: Building | None = None, **sim: object
) -> AsyncIterator[tuple[World, FakeRrc]]:
    """A world of `building`, an RRC that sends `robot_map` (default the same) and the agent
    of robot 1A, idle on its charger."""
    async with contextlib.AsyncExitStack() as stack:
        world, info = await stack.enter_async_context(running_world(building=building, **sim))
        rrc = await stack.enter_async_context(fake_rrc(robot_map or building))
        await stack.enter_async_context(running_agent(rrc, info))
        await idle(rrc)
        yield world, rrc


def assign(rrc: FakeRrc, source: str, destination: str, job_id: int = 1) -> p.AssignJob:
    return p.AssignJob(
        seq=rrc.next_seq(),
        job_id=job_id,
        order_id=f"order-{job_id}",
        source=source,
        destination=destination,
        map_version=1,
    )


def ended(job_id: int = 1):
    return lambda m: (
        isinstance(m, p.JobEvent) and m.job_id == job_id and m.kind in ("finished", "failed")
    )


def events(rrc: FakeRrc, job_id: int = 1) -> list[p.JobEvent]:
    return [m for m in rrc.of(p.JobEvent) if m.job_id == job_id]


async def idle(rrc: FakeRrc) -> None:
    await rrc.wait_for(lambda m: isinstance(m, p.State) and m.status in ("idle", "charging"))


async def home_and_charging(world: World, robot: str = "1A", timeout: float = 20.0) -> None:
    """Wait until the robot stands on its charger and charges."""
    sim = world.robots[robot]
    async with asyncio.timeout(timeout):
        while not sim.batteries.charging or sim.in_motion:
            await asyncio.sleep(0.05)


def with_far_station(door_controller: bool) -> Building:
    """The small building with a station `far2` past door D2 (x = 10 on floor 2), under a
    landmark of its own (208)."""
    building = small_building(door_controller=door_controller)
    floor = building.floors[0]
    node = next(n for n in floor.nodes if n.id == "k2c")
    node.kind = "station"
    floor.stations.append(Station(id="far2", name="Far bench", node="k2c", heading=0.0))
    floor.landmarks.append(Landmark(id=208, x=10.0, y=0.0, orientation=0))  # over the bench
    return building


def without_landmark(building: Building, landmark_id: int) -> Building:
    copy = building.model_copy(deep=True)
    for floor in copy.floors:
        floor.landmarks = [lm for lm in floor.landmarks if lm.id != landmark_id]
    return copy


# ------------------------------------------------------------------ (a) missing landmark


def test_a_landmark_missing_from_the_map_is_inferred_reported_once_and_the_job_completes():
    async def scenario() -> None:
        truth = small_building()
        async with scene(truth, without_landmark(truth, 202)) as (world, rrc):
            await rrc.send(assign(rrc, "st2", "st3"))
            done = await rrc.wait_for(ended(), timeout=60)
            assert done.kind == "finished", (done, events(rrc)[-3:])
            inferred = [
                m for m in rrc.of(p.State) if m.pose is not None and m.pose.unknown_landmark == 202
            ]
            assert inferred, "no state showed the fix inferred for landmark 202"
            assert all(m.pose.inferred for m in inferred)
            unknown = [e for e in events(rrc) if e.kind == "landmark_unknown"]
            # Driven under twice (out and home): one event, naming the ID and the version.
            assert [e.landmark for e in unknown] == [202]
            assert unknown[0].detail == "landmark 202 seen but not in the map version 1"
            await home_and_charging(world)

    run(scenario())


def test_the_route_landmark_is_taken_only_where_dead_reckoning_agrees():
    """A misread ID near the next planned landmark is read as it; one 2 m off is not."""
    from maps.index import BuildingIndex
    from robot_agent.localization import Localizer, reading_for_pose
    from robot_agent.stargazer import format_line

    index = BuildingIndex(small_building())
    localizer = Localizer(index)
    placed = index.landmark(203)
    assert placed is not None
    misread = format_line([reading_for_pose(placed, 4.1, 0.05, 0.0)]).replace("I203", "I999")
    near = p.Pose(x=4.05, y=0.0, theta=0.0, floor=2)
    result = localizer.update(misread, planned_next_landmark=203, expected=near)
    assert result.status == "inferred" and result.pose is not None
    assert (round(result.pose.x, 3), round(result.pose.y, 3), result.pose.landmark) == (
        4.1,
        0.05,
        203,
    )
    far = p.Pose(x=2.0, y=0.0, theta=0.0, floor=2)  # 2 m from where 203 would put it
    assert localizer.update(misread, planned_next_landmark=203, expected=far).status == "unknown"


# ------------------------------------------------------------------ (b) multi-ID


def test_a_multi_id_line_listing_the_far_landmark_first_fixes_on_the_near_one():
    async def scenario() -> None:
        building = small_building()
        # A second landmark 1.03 m from the charger: both in view there, the far one first.
        building.floors[0].landmarks.append(Landmark(id=207, x=0.9, y=0.5, orientation=90))
        async with scene(building, multi_id=True, multi_id_far_first=True) as (world, rrc):
            state = await rrc.wait_for(lambda m: isinstance(m, p.State) and m.pose is not None)
            assert isinstance(state, p.State) and state.pose is not None
            line = world.stargazer_line(world.robots["1A"])
            assert line.startswith("~^2I207|"), line  # the far one comes first
            assert state.pose.landmark == 201 and not state.pose.inferred
            assert math.hypot(state.pose.x, state.pose.y) < 0.06

    run(scenario())


# ------------------------------------------------------------------ (c) doors ahead


def test_a_door_the_controller_opens_late_is_waited_for_before_it_never_bumped():
    async def scenario() -> None:
        building = with_far_station(door_controller=True)
        async with scene(building, door_open_delay=6.0) as (world, rrc):
            await rrc.send(assign(rrc, "st2", "far2"))
            done = await rrc.wait_for(ended(), timeout=60)
            assert done.kind == "finished", (done, events(rrc)[-3:])
            robot = world.robots["1A"]
            assert robot.bumps == 0  # it waited before the door
            await home_and_charging(world)
            assert robot.bumps == 0  # and again on the way home

    run(scenario())


def test_a_door_that_never_opens_fails_the_job_with_door_failure_and_the_robot_goes_home():
    async def scenario() -> None:
        building = with_far_station(door_controller=True)
        async with scene(building, stuck_doors=["D2"]) as (world, rrc):
            await rrc.send(assign(rrc, "st2", "far2"))
            done = await rrc.wait_for(ended(), timeout=60)
            assert isinstance(done, p.JobEvent)
            assert (done.kind, done.reason) == ("failed", "door_failure")
            assert "door D2 stayed shut" in done.detail
            await home_and_charging(world)
            robot = world.robots["1A"]
            assert math.hypot(robot.x, robot.y) < 0.05 and robot.bumps == 0
            assert not robot.holding  # the plate went back to st2 first

    run(scenario())


def test_a_door_without_controller_is_watched_with_the_sonar_until_it_opens():
    async def scenario() -> None:
        async with scene(with_far_station(door_controller=False)) as (world, rrc):
            await rrc.send(assign(rrc, "st2", "far2"))
            done = await rrc.wait_for(ended(), timeout=60)
            assert done.kind == "finished", (done, events(rrc)[-3:])
            assert world.robots["1A"].bumps == 0

    run(scenario())


# ------------------------------------------------------------------ (d) docking


def test_docking_on_a_charger_that_gives_no_current_is_a_named_failure():
    async def scenario() -> None:
        building = with_far_station(door_controller=False)
        async with scene(building, dead_chargers=["ch_2a"]) as (world, rrc):
            await rrc.send(assign(rrc, "st2", "far2"))
            problem = await rrc.wait_for(
                lambda m: isinstance(m, p.JobEvent) and m.reason == "docking_failure",
                timeout=60,
            )
            assert isinstance(problem, p.JobEvent) and problem.kind == "problem"
            assert "no charging current on ch_2a after 2 dockings" in problem.detail
            robot = world.robots["1A"]
            assert math.hypot(robot.x, robot.y) < 0.08  # it did dock, at the charger node
            assert not robot.batteries.charging

    run(scenario())


def test_docking_reverses_onto_the_charger_facing_its_heading_and_charges():
    async def scenario() -> None:
        async with scene(with_far_station(door_controller=False)) as (world, rrc):
            await rrc.send(assign(rrc, "st2", "far2"))
            await rrc.wait_for(ended(), timeout=60)
            await home_and_charging(world)
            robot = world.robots["1A"]
            assert math.hypot(robot.x, robot.y) < 0.05
            assert abs(robot.theta) < 5.0  # ch_2a's heading is 0: it backed in
            phases = [e.phase for e in events(rrc) if e.kind == "phase"]
            assert phases[-2:] == ["to_charger", "docking"]

    run(scenario())


# ------------------------------------------------------------------ (e) depth


def test_a_button_seen_at_0_35_m_is_not_pressed_the_robot_backs_off_and_presses_from_further():
    async def scenario() -> None:
        truth = small_building()
        # The map's entry point is 15 cm nearer the door than the real one: from there the
        # camera sees the hall button at 0.35 m, below the 0.5 m the depth sensor needs.
        wrong = truth.model_copy(deep=True)
        entry = next(n for n in wrong.floors[0].nodes if n.id == "e2")
        entry.y += 0.15
        async with scene(truth, wrong) as (_world, rrc):
            await rrc.send(assign(rrc, "st2", "st3"))
            done = await rrc.wait_for(ended(), timeout=90)
            assert done.kind == "finished", (done, events(rrc)[-3:])
            # (The sample geometry puts the camera 0.50 m from the button at the right entry
            # point, so a back-off of a few millimetres may come on floor 3 as well.)
            # How near exactly depends on where the robot stopped (its localization noise):
            # about 0.35 m, never the 0.5 m it needs.
            backed = [e.detail for e in events(rrc) if "backing off" in e.detail]
            near = [d for d in backed if d.startswith("entry button: depth 0.")]
            assert near, backed
            found = re.fullmatch(
                r"entry button: depth (0\.\d+) m is below the 0\.500 m the depth sensor "
                r"needs; backing off (0\.\d+) m and looking again",
                near[0],
            )
            assert found, near[0]
            depth, back = float(found[1]), float(found[2])
            assert depth < 0.48, near[0]
            # Back far enough for the depth sensor, at most to 4 cm past 0.5 m (less where
            # that would leave the button out of the arm's reach: `backoff_m`).
            assert 0.5 - depth - 0.006 <= back <= 0.5 + 0.04 - depth + 0.006

    run(scenario())
