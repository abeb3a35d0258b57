"""Cargo and cars after a fault: the agent's side (issue: orphaned plates, shared cars).

The robot reports the plate it carries and the car it stands in; started inside a car it
gets out (holding the lease) before it takes work; `return_payload` puts an ended job's
plate down; a granted car that holds another robot is not entered. Each test runs a
simulated world, a real agent process loop and a small RRC (tests/sim/fake_rrc.py).
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator

from robot_agent import protocol as p
from robot_agent.agent import RobotAgent
from robot_agent.settings import AgentSettings
from robot_agent.sim.world import RobotSpec, World
from tests.sim.conftest import HOST, rmc_client, running_world, small_building
from tests.sim.fake_rrc import FakeRrc, fake_rrc

IN_CAR = RobotSpec("1A", start=(2, "c2"), heading=-90.0)  # in E1's car, facing its door


def run(coro):
    return asyncio.run(coro)


@contextlib.asynccontextmanager
async def running_agent(
    rrc: FakeRrc, info: dict, robot: str = "1A", controller: bool = True
) -> AsyncIterator[RobotAgent]:
    """The agent of `robot` against the world of `info` and the RRC `rrc`."""
    controllers = {"E1": f"{HOST}:{info['elevators']['E1']['port']}"} if controller else {}
    settings = AgentSettings(
        robot_id=robot,
        server_url=rrc.url,
        token="test",
        rmc_port=info["robots"][robot]["port"],
        charger="ch_2a",
        controllers=controllers,
        state_interval_s=0.05,
        reconnect_max_s=0.5,
    )
    agent = RobotAgent(settings)
    task = asyncio.create_task(agent.run())
    try:
        yield agent
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task


def is_state(**fields: object):
    return lambda m: isinstance(m, p.State) and all(getattr(m, k) == v for k, v in fields.items())


def available(m: p.Message) -> bool:
    return isinstance(m, p.State) and m.status in ("idle", "charging")


def assign(rrc: FakeRrc, job_id: int = 1) -> p.AssignJob:
    return p.AssignJob(
        seq=rrc.next_seq(),
        job_id=job_id,
        order_id=f"order-{job_id}",
        source="st2",
        destination="st3",
        map_version=1,
    )


def inside(world: World, robot: str = "1A") -> bool:
    return world.cabin_of(world.robots[robot]) is not None


# ------------------------------------------------------------------ the RMC's gripper


def test_gripper_reports_whether_the_arm_holds_a_plate() -> None:
    async def scenario() -> None:
        async with (
            running_world([RobotSpec("1A", start=(2, "s2"))]) as (world, info),
            rmc_client(info) as rmc,
        ):
            assert await rmc.raw("GRIPPER") == "GRIPPER 0"
            assert await rmc.gripper() is False
            await rmc.grasp()
            assert await rmc.gripper() is True
            assert world.robots["1A"].holding
            await rmc.place()
            assert await rmc.gripper() is False

    run(scenario())


# ------------------------------------------------------------------ 2, 3, 5: in a car


def test_an_agent_started_in_a_car_reports_it_and_leaves_it_before_taking_work() -> None:
    async def scenario() -> None:
        async with (
            running_world([IN_CAR]) as (world, info),
            fake_rrc(small_building(), auto_grant=False) as rrc,
            running_agent(rrc, info),
        ):
            assert inside(world)
            hello = await rrc.wait_for(lambda m: isinstance(m, p.Hello))
            assert hello.elevator == "E1"  # the controller lists it (no map yet)
            assert hello.payload is None and hello.leases == []
            await rrc.wait_for(is_state(elevator="E1", status="executing"))
            claim = await rrc.wait_for(lambda m: isinstance(m, p.LeaseRequest))
            assert (claim.elevator_id, claim.from_floor, claim.to_floor) == ("E1", 2, 2)

            # Without the lease it stays in the car, and refuses work.
            job = assign(rrc)
            await rrc.send(job)
            refusal = await rrc.reply_to(job)
            assert isinstance(refusal, p.ErrorReply) and refusal.code == "busy"
            assert "leaving the elevator E1" in refusal.message
            await world.clock.sleep(5.0)
            assert inside(world)

            await rrc.grant("E1")
            await rrc.wait_for(lambda m: isinstance(m, p.LeaseRelease), timeout=15)
            released = rrc.index_of(lambda m: isinstance(m, p.LeaseRelease))
            assert not inside(world)
            truth = world.robots["1A"]
            assert truth.floor == 2 and abs(truth.x - 6.0) < 0.2 and abs(truth.y - 2.0) < 0.2
            # Only out of the car (lease released) does it report itself available.
            await rrc.wait_for(is_state(status="idle"))
            free = rrc.index_of(is_state(status="idle"))
            assert free is not None and released is not None and free > released
            last = rrc.of(p.State)[-1]
            assert last.elevator is None and last.pose is not None and last.pose.floor == 2

            job = assign(rrc, job_id=2)
            await rrc.send(job)
            assert isinstance(await rrc.reply_to(job), p.Ack)

    run(scenario())


# ------------------------------------------------------------------ 6: return_payload


def returned_events(rrc: FakeRrc, job_id: int) -> list[p.JobEvent]:
    return [e for e in rrc.of(p.JobEvent) if e.job_id == job_id]


def give_back(rrc: FakeRrc, job_id: int = 7, event_seq_from: int = 5) -> p.ReturnPayload:
    return p.ReturnPayload(
        seq=rrc.next_seq(),
        job_id=job_id,
        station="st2",
        event_seq_from=event_seq_from,
        reason="lost",
    )


def test_return_payload_puts_the_plate_down_reports_returned_and_goes_home() -> None:
    async def scenario() -> None:
        async with (
            running_world([RobotSpec("1A", start=(2, "k2a"), holding=True)]) as (world, info),
            fake_rrc(small_building()) as rrc,
            running_agent(rrc, info),
        ):
            hello = await rrc.wait_for(lambda m: isinstance(m, p.Hello))
            assert hello.payload == p.Payload()  # the gripper holds; whose, the RRC knows
            assert hello.elevator is None
            await rrc.wait_for(is_state(status="idle", payload=p.Payload()))
            job = assign(rrc)
            await rrc.send(job)
            refusal = await rrc.reply_to(job)
            assert isinstance(refusal, p.ErrorReply) and "plate" in refusal.message

            back = give_back(rrc)
            await rrc.send(back)
            assert isinstance(await rrc.reply_to(back), p.Ack)
            again = back.model_copy(update={"seq": rrc.next_seq()})
            await rrc.send(again)  # a retransmission: acknowledged, not run twice
            assert isinstance(await rrc.reply_to(again), p.Ack)
            busy = assign(rrc, job_id=2)
            await rrc.send(busy)
            refusal = await rrc.reply_to(busy)
            assert isinstance(refusal, p.ErrorReply) and refusal.code == "busy"
            assert "returning the plate of job 7" in refusal.message
            await rrc.wait_for(
                is_state(status="executing", job_id=7, payload=p.Payload(job_id=7, station="st2"))
            )

            await rrc.wait_for(lambda m: isinstance(m, p.JobEvent) and m.kind == "returned")
            assert not world.robots["1A"].holding
            await rrc.wait_for(lambda m: isinstance(m, p.JobEvent) and m.phase == "docking")
            events = returned_events(rrc, 7)
            assert [(e.event_seq, e.kind, e.phase) for e in events] == [
                (5, "phase", "to_source"),
                (6, "phase", "placing"),
                (7, "returned", "placing"),
                (8, "phase", "to_charger"),
                (9, "phase", "docking"),
            ]
            assert events[0].detail == "returning the plate to st2"
            assert events[2].detail == "plate put down at st2"
            await rrc.wait_for(lambda m: is_state(payload=None)(m) and m.status != "executing")
            assert world._docked(world.robots["1A"])

    run(scenario())


def test_a_failed_place_is_a_problem_and_the_plate_stays_reported() -> None:
    async def scenario() -> None:
        robots = [RobotSpec("1A", start=(2, "k2a"), holding=True)]
        async with (
            running_world(robots, fail_arm=1.0) as (world, info),
            fake_rrc(small_building()) as rrc,
            running_agent(rrc, info),
        ):
            await rrc.wait_for(is_state(status="idle"))
            await rrc.send(give_back(rrc, event_seq_from=3))
            await rrc.wait_for(lambda m: isinstance(m, p.JobEvent) and m.phase == "docking")
            events = returned_events(rrc, 7)
            assert [(e.event_seq, e.kind) for e in events] == [
                (3, "phase"),
                (4, "phase"),
                (5, "problem"),
                (6, "phase"),
                (7, "phase"),
            ]
            problem = events[2]
            assert problem.reason == "arm_failure"
            assert "the plate is still on the robot" in problem.detail
            assert world.robots["1A"].holding
            after = len(rrc.received)
            await rrc.wait_for(
                lambda m: (
                    rrc.received.index(m) >= after
                    and is_state(payload=p.Payload(job_id=7, station="st2"))(m)
                    and m.status != "executing"
                )
            )

    run(scenario())


def test_started_in_a_car_with_a_plate_it_leaves_the_car_before_returning_the_plate() -> None:
    async def scenario() -> None:
        robots = [RobotSpec("1A", start=(2, "c2"), heading=-90.0, holding=True)]
        async with (
            running_world(robots) as (world, info),
            fake_rrc(small_building()) as rrc,
            running_agent(rrc, info),
        ):
            hello = await rrc.wait_for(lambda m: isinstance(m, p.Hello))
            assert (hello.elevator, hello.payload) == ("E1", p.Payload())
            await rrc.send(give_back(rrc, event_seq_from=1))
            await rrc.wait_for(lambda m: isinstance(m, p.JobEvent) and m.kind == "returned")
            released = rrc.index_of(lambda m: isinstance(m, p.LeaseRelease))
            first = rrc.index_of(lambda m: isinstance(m, p.JobEvent))
            assert released is not None and first is not None and released < first
            assert not world.robots["1A"].holding and not inside(world)

    run(scenario())


def test_without_a_controller_it_presses_the_panel_button_to_get_out() -> None:
    """No AEC: the car's floor is not known; the robot sends it to its home floor (2) with
    the cabin panel, as on a ride, and drives out there."""

    async def scenario() -> None:
        building = small_building()
        building.elevators[0].door_time = 8.0  # time to turn from the panel to the door
        async with (
            running_world([IN_CAR], building=building) as (world, info),
            fake_rrc(building) as rrc,
            running_agent(rrc, info, controller=False),
        ):
            hello = await rrc.wait_for(lambda m: isinstance(m, p.Hello))
            assert hello.elevator is None  # no controller, no map: it cannot know yet
            await rrc.wait_for(is_state(elevator="E1"))  # the cabin landmark says so
            await rrc.wait_for(lambda m: isinstance(m, p.LeaseRelease), timeout=30)
            assert not inside(world) and world.robots["1A"].floor == 2
            await rrc.wait_for(is_state(status="idle", elevator=None))

    run(scenario())


# ------------------------------------------------------------------ 7: an occupied car


def test_a_granted_car_with_another_robot_inside_is_not_entered_until_it_is_empty() -> None:
    async def scenario() -> None:
        robots = [RobotSpec("1A"), RobotSpec("2B", start=(2, "c2"))]
        async with (
            running_world(robots) as (world, info),
            fake_rrc(small_building()) as rrc,  # grants whatever is asked: a faulty RRC
            running_agent(rrc, info),
        ):
            await rrc.wait_for(available)
            job = assign(rrc)
            await rrc.send(job)
            waiting = await rrc.wait_for(
                lambda m: isinstance(m, p.JobEvent) and "holds 2B" in m.detail, timeout=30
            )
            assert waiting.phase == "elevator_entry"
            await world.clock.sleep(20.0)
            assert not inside(world, "1A")
            two_b = world.robots["2B"]  # 2B gets out
            two_b.x, two_b.y = 6.0, 0.0
            world.moved(two_b)
            while not inside(world, "1A"):
                await world.clock.sleep(0.5)
            assert world.elevators["E1"].occupancy.max_ever == 1

    run(scenario())


# ------------------------------------------------------------------ 4: reconnect mid-ride


def test_a_reconnect_during_the_ride_reclaims_the_lease_and_does_not_stop_the_ride() -> None:
    async def scenario() -> None:
        async with (
            # slower than the others: the ride must outlast the agent's reconnect on a busy
            # machine (at 50x it can be over in a few hundred milliseconds)
            running_world([RobotSpec("1A")], speed=25.0) as (world, info),
            fake_rrc(small_building()) as rrc,
            running_agent(rrc, info),
        ):
            await rrc.wait_for(available)
            job = assign(rrc)
            await rrc.send(job)
            await rrc.wait_for(
                lambda m: isinstance(m, p.JobEvent) and m.phase == "elevator_ride", timeout=30
            )
            await rrc.drop()
            hellos = 2
            await rrc.wait_for(lambda m: len(rrc.of(p.Hello)) == hellos, timeout=10)
            hello = rrc.of(p.Hello)[-1]
            assert hello.leases == ["E1"] and hello.active_jobs == [1]
            after = rrc.received.index(hello)
            claim = await rrc.wait_for(
                lambda m: isinstance(m, p.LeaseRequest) and rrc.received.index(m) > after
            )
            assert (claim.elevator_id, claim.from_floor, claim.to_floor) == ("E1", 2, 3)
            await rrc.wait_for(
                lambda m: (
                    isinstance(m, p.JobEvent)
                    and m.phase == "to_destination"
                    and rrc.received.index(m) > after
                ),
                timeout=30,
            )
            events = [(e.kind, e.phase, e.detail) for e in rrc.of(p.JobEvent)]
            assert not [e for e in events if e[0] in ("problem", "failed")], events
            assert world.robots["1A"].floor == 3 and not inside(world)
            release = rrc.index_of(lambda m: isinstance(m, p.LeaseRelease))
            assert release is not None and release > rrc.received.index(claim)

    run(scenario())
