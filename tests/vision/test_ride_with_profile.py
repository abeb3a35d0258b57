"""Rides in the simulator with the elevator's panel profile (issue 18).

A real agent loop, a simulated world and a small RRC (tests/sim/fake_rrc.py), with no
elevator controller: the car can only be called and sent by the camera finding its
buttons, so a finished job proves the floor button was found on the panel.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator

from maps.model import Building, Elevator, Floor, PanelProfile, Reference
from robot_agent import protocol as p
from robot_agent.agent import RobotAgent
from robot_agent.settings import AgentSettings
from robot_agent.sim.world import RobotSpec
from tests.sim.conftest import running_world, small_building
from tests.sim.fake_rrc import FakeRrc, fake_rrc

# Floor number -> the suffix of its node ids in the copies of small_building's floor 2.
FLOORS = {-1: "m1", 0: "0", 1: "1", 2: "2"}
RIDE_TIMEOUT_S = 240.0


def german_building() -> Building:
    """small_building's floor 2 four times, as floors -1, 0, 1, 2, one elevator serving
    them all whose panel reads -1, 0, 1, 2 (labels left of round buttons)."""
    template = small_building().floors[0]
    # Every floor at the template's reference (see the note in the occlusion test).
    floors = []
    for k, (number, tag) in enumerate(FLOORS.items()):
        data = template.model_dump()
        data["number"] = number
        for landmark in data["landmarks"]:
            landmark["id"] = 1000 * (k + 1) + landmark["id"] % 100
        for key in ("nodes", "paths", "stations", "doors"):
            for item in data[key]:
                item["id"] = item["id"].replace("2", tag)
        for node_list in (path["nodes"] for path in data["paths"]):
            node_list[:] = [n.replace("2", tag) for n in node_list]
        for station in data["stations"]:
            station["node"] = station["node"].replace("2", tag)
        for door in data["doors"]:
            door.update({x: door[x].replace("2", tag) for x in ("path", "a", "b")})
        floors.append(Floor.model_validate(data))
    elevator = Elevator(
        id="E1",
        entries={n: f"e{t}" for n, t in FLOORS.items()},
        cabins={n: f"c{t}" for n, t in FLOORS.items()},
        cabin_landmark=900,
        travel_time_per_floor=4.0,
        door_time=3.0,
        panel=PanelProfile(labels={n: str(n) for n in FLOORS}, label_side="left"),
    )
    return Building(name="german", floors=floors, elevators=[elevator])


@contextlib.asynccontextmanager
async def running_agent(rrc: FakeRrc, info: dict, charger: str) -> AsyncIterator[RobotAgent]:
    """The agent of robot 1A, with no elevator controller (no AEC to fall back to)."""
    settings = AgentSettings(
        robot_id="1A",
        server_url=rrc.url,
        token="test",
        rmc_port=info["robots"]["1A"]["port"],
        charger=charger,
        controllers={},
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


async def ride_job(
    building: Building,
    start: tuple[int, str],
    source: str,
    destination: str,
    charger: str,
    **sim: object,
) -> list[p.JobEvent]:
    """Run one transport job and return its events once it ended."""
    async with (
        running_world([RobotSpec("1A", start=start)], building, **sim) as (world, info),
        fake_rrc(building) as rrc,
        running_agent(rrc, info, charger),
    ):
        await rrc.wait_for(lambda m: isinstance(m, p.State) and m.status in ("idle", "charging"))
        job = p.AssignJob(
            seq=rrc.next_seq(),
            job_id=1,
            order_id="order-1",
            source=source,
            destination=destination,
            map_version=1,
        )
        await rrc.send(job)
        assert isinstance(await rrc.reply_to(job), p.Ack)
        ended = ("finished", "failed", "problem", "cancelled")
        await rrc.wait_for(
            lambda m: isinstance(m, p.JobEvent) and m.kind in ended, timeout=RIDE_TIMEOUT_S
        )
        assert world.robots["1A"].floor in building.elevators[0].entries
        return [m for m in rrc.received if isinstance(m, p.JobEvent)]


def test_a_ride_between_floors_minus_one_and_two_uses_the_panel_profile() -> None:
    events = asyncio.run(ride_job(german_building(), (-1, "km1a"), "stm1", "st2", "ch_m1a"))
    kinds = [e.kind for e in events]
    assert "finished" in kinds, [(e.kind, e.phase, e.reason, e.detail) for e in events][-6:]
    assert not any(e.kind == "problem" for e in events)


def test_a_half_occluded_first_panel_frame_is_answered_after_looking_again() -> None:
    # The first panel frame of each ride shows a passenger's shoulder over the panel until
    # the robot moves; the paper's retries from the same spot would see it too, and there
    # is no controller to fall back to: only the look from closer can find the button.
    building = small_building()
    building.elevators[0].panel = PanelProfile(labels={2: "2", 3: "3"}, label_side="left")
    # Floor 3 at floor 2's reference: with small_building's reference (100, 0) the robot
    # misses station st3 by more than 0.1 m after any ride (on main too; not a vision
    # matter, reported).
    building.floors[1].reference = Reference(x=0.0, y=0.0)
    events = asyncio.run(
        ride_job(building, (2, "k2a"), "st2", "st3", "ch_2a", panel_occluded_first=True)
    )
    assert "finished" in [e.kind for e in events], [(e.kind, e.phase, e.detail) for e in events][
        -5:
    ]
