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
