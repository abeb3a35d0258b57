"""A small two-floor building and a running simulated world for the simulator tests."""

from __future__ import annotations

import contextlib
from collections.abc import AsyncIterator

from maps.model import Building, Door, Elevator, Floor, Landmark, Node, Path, Reference, Station
from robot_agent.rmc import ElevatorControllerClient, RmcClient
from robot_agent.sim.settings import SimSettings
from robot_agent.sim.world import RobotSpec, World

HOST = "127.0.0.1"


def small_building(door_controller: bool = False) -> Building:
    """Floor 2: charger at x=0, station at x=4, landmarks every 2 m to x=6, a far one at 12.

    An auto door D1 between x=6 and x=10 (controlled when asked), the elevator E1 north of
    x=6. Floor 3 is the same shape with the building reference at (100, 0).
    """

    def floor(number: int, ref_x: float) -> Floor:
        base = number * 100
        return Floor(
            number=number,
            reference=Reference(x=ref_x, y=0.0),
            landmarks=[
                Landmark(id=base + 1, x=0.0, y=0.0, orientation=0),
                Landmark(id=base + 2, x=2.0, y=0.0, orientation=90),
                Landmark(id=base + 3, x=4.0, y=0.0, orientation=180),
                Landmark(id=base + 4, x=6.0, y=0.0, orientation=-90),
                Landmark(id=base + 5, x=12.0, y=0.0, orientation=0),
                Landmark(id=base + 6, x=6.0, y=2.0, orientation=0),
            ],
            nodes=[
                Node(id=f"ch{number}", x=0.0, y=0.0, kind="charger"),
                Node(id=f"k{number}a", x=2.0, y=0.0),
                Node(id=f"s{number}", x=4.0, y=0.0, kind="station"),
                Node(id=f"k{number}b", x=6.0, y=0.0),
                Node(id=f"k{number}c", x=10.0, y=0.0),
                Node(id=f"e{number}", x=6.0, y=2.0, kind="elevator_entry"),
                Node(id=f"c{number}", x=6.0, y=3.5, kind="cabin"),
            ],
            paths=[
                Path(
                    id=f"bb{number}",
                    kind="backbone",
                    nodes=[
                        f"ch{number}",
                        f"k{number}a",
                        f"s{number}",
                        f"k{number}b",
                        f"k{number}c",
                    ],
                ),
                Path(
                    id=f"el{number}",
                    kind="elevator",
                    nodes=[f"k{number}b", f"e{number}", f"c{number}"],
                ),
            ],
            stations=[
                Station(id=f"st{number}", name=f"Station {number}", node=f"s{number}"),
                *(
                    [Station(id="ch_2a", name="Charger A", kind="charger", node="ch2")]
                    if number == 2
                    else []
                ),
            ],
            doors=[
                Door(
                    id=f"D{number}",
                    path=f"bb{number}",
                    a=f"k{number}b",
                    b=f"k{number}c",
                    controller="127.0.0.1:0" if door_controller else None,
                )
            ],
        )

    return Building(
        name="small",
        floors=[floor(2, 0.0), floor(3, 100.0)],
        elevators=[
            Elevator(
                id="E1",
                entries={2: "e2", 3: "e3"},
                cabins={2: "c2", 3: "c3"},
                cabin_landmark=900,
                travel_time_per_floor=4.0,
                door_time=3.0,
            )
        ],
    )


@contextlib.asynccontextmanager
async def running_world(
    robots: list[RobotSpec] | None = None,
    building: Building | None = None,
    **settings: object,
) -> AsyncIterator[tuple[World, dict]]:
    """A started world (fast by default) and its port info; closed afterwards."""
    options = {"speed": 50.0, "seed": 7, **settings}
    world = World(building or small_building(), robots or [RobotSpec("1A")], SimSettings(**options))
    info = await world.start(HOST, 0)
    try:
        yield world, info
    finally:
        await world.close()


@contextlib.asynccontextmanager
async def rmc_client(info: dict, robot: str = "1A") -> AsyncIterator[RmcClient]:
    client = RmcClient()
    await client.connect(HOST, info["robots"][robot]["port"])
    try:
        yield client
    finally:
        await client.close()


@contextlib.asynccontextmanager
async def aec_client(info: dict, elevator: str = "E1") -> AsyncIterator[ElevatorControllerClient]:
    client = ElevatorControllerClient()
    await client.connect(HOST, info["elevators"][elevator]["port"])
    try:
        yield client
    finally:
        await client.close()
