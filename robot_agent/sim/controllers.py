"""Controllers on TCP: the automated elevator controller (AEC, paper 3.4) and door controllers.

Same line conventions as the RMC (docs/rmc-protocol.md). The AEC is the robot's fallback
when pressing the entry button fails; with `controller_offline` it answers every request
with `ERR offline ...`.
"""

from __future__ import annotations

import asyncio
from typing import TYPE_CHECKING

from robot_agent.sim.doors import SimDoor
from robot_agent.sim.elevator import SimElevator
from robot_agent.sim.lines import BadRequest, arity, number, serve_lines

if TYPE_CHECKING:  # the world starts these servers: no import back at run time
    from robot_agent.sim.world import World


def _floor(word: str) -> int:
    try:
        return int(word)
    except ValueError:
        raise BadRequest(f"floor is not an integer: {word[:20]!r}") from None


class ElevatorControllerHandler:
    def __init__(self, world: World, elevator: SimElevator) -> None:
        self.world = world
        self.elevator = elevator

    async def __call__(self, words: list[str]) -> str:
        command = words[0].upper()
        if self.world.settings.controller_offline:
            return f"ERR offline controller of {self.elevator.id} is offline"
        e = self.elevator
        if command in ("CALL", "GOTO"):
            arity(words, 1, f"{command} <floor>")
            floor = _floor(words[1])
            try:
                e.request(floor)
            except ValueError as exc:
                return f"ERR bad_floor {exc}"
            return "OK CALLED" if command == "CALL" else "OK GOING"
        if command == "STATUS":
            arity(words, 0, "STATUS")
            return f"OK STATUS {e.car_floor} {e.door} {int(e.moving)}"
        if command == "HOLD":
            arity(words, 1, "HOLD <seconds>")
            seconds = number(words[1], "seconds")
            if not 0 <= seconds <= 600:
                raise BadRequest("seconds out of range (0..600)")
            e.hold(seconds)
            return "OK HELD"
        if command == "OCCUPANTS":
            arity(words, 0, "OCCUPANTS")
            ids = " ".join(sorted(e.occupancy.inside))
            return f"OK OCCUPANTS {e.occupancy.max_ever} {ids}".rstrip()
        if command == "PING":
            return "OK PONG"
        raise BadRequest(f"unknown request {words[0][:20]!r} (CALL|GOTO|STATUS|HOLD|OCCUPANTS)")


class DoorControllerHandler:
    def __init__(self, door: SimDoor) -> None:
        self.door = door

    async def __call__(self, words: list[str]) -> str:
        command = words[0].upper()
        if command == "OPEN":
            arity(words, 0, "OPEN")
            self.door.open()
            return "OK OPENING"
        if command == "STATUS":
            arity(words, 0, "STATUS")
            return f"OK DOOR {self.door.state}"
        if command == "PING":
            return "OK PONG"
        raise BadRequest(f"unknown request {words[0][:20]!r} (OPEN|STATUS)")


async def serve_elevator_controller(
    world: World, elevator: SimElevator, host: str, port: int
) -> asyncio.Server:
    """Start the AEC of `elevator` on (host, port)."""
    return await serve_lines(
        ElevatorControllerHandler(world, elevator), host, port, world.connections
    )


async def serve_door_controller(
    world: World, door: SimDoor, host: str, port: int
) -> asyncio.Server:
    """Start the controller of `door` on (host, port)."""
    return await serve_lines(DoorControllerHandler(door), host, port, world.connections)
