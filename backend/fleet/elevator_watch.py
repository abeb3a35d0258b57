"""The elevator panel's view of the cars: each automated controller (AEC, paper 3.4) asked
for its car's floor and door at a steady rate, off the hub's task.

The RRC speaks the controllers' line protocol (docs/rmc-protocol.md: `STATUS` ->
`OK STATUS <floor> <door> <moving>`) with the agent's client; a controller that does not
answer, or answers `ERR`, is `offline` with its error, and a car without a controller is
`none`. Readings go to the hub as commands (`ElevatorLeases.take_reading`), which publishes
the ones that changed on the events stream.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Literal

from robot_agent.rmc import ElevatorControllerClient, RmcConnectionError, RmcError

if TYPE_CHECKING:
    from backend.fleet.hub import FleetHub

log = logging.getLogger(__name__)

ControllerHealth = Literal["ok", "offline", "none"]


@dataclass(frozen=True)
class CarReading:
    """What a car's controller said last: its health, and where car and door are."""

    controller: ControllerHealth
    floor: int | None = None
    door: str | None = None  # open | closed | opening | closing
    moving: bool | None = None
    error: str | None = None
    checked_at: datetime | None = None

    def same_as(self, other: CarReading | None) -> bool:
        """Equal but for when it was read (an unchanged car is not published again)."""
        return other is not None and (
            self.controller,
            self.floor,
            self.door,
            self.moving,
            self.error,
        ) == (other.controller, other.floor, other.door, other.moving, other.error)


def parse_address(address: str | None) -> tuple[str, int] | None:
    """`host:port`, or None for none (or the map's placeholder port 0)."""
    if not address:
        return None
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit() or int(port) == 0:
        return None
    return host, int(port)


async def read_car(address: tuple[str, int] | None, timeout_s: float) -> CarReading:
    """Ask one controller for its car's `STATUS`."""
    now = datetime.now(UTC)
    if address is None:
        return CarReading("none", checked_at=now)
    client = ElevatorControllerClient()
    try:
        async with asyncio.timeout(timeout_s):
            await client.connect(*address, timeout=timeout_s)
            status = await client.status()
    except (OSError, TimeoutError, RmcConnectionError, RmcError, ValueError, IndexError) as exc:
        error = str(exc) or type(exc).__name__
        return CarReading("offline", error=f"{address[0]}:{address[1]}: {error}", checked_at=now)
    finally:
        with contextlib.suppress(Exception):
            await client.close()
    return CarReading("ok", status.floor, status.door, status.moving, checked_at=now)


class ElevatorWatch:
    """One task asking every elevator of the current map's controller, in turn."""

    def __init__(self, hub: FleetHub) -> None:
        self.hub = hub

    async def run(self) -> None:
        settings = self.hub.settings
        while True:
            building = self.hub.map.building if self.hub.map else None
            for elevator in building.elevators if building else []:
                override = settings.elevator_controllers.get(elevator.id)
                address = parse_address(override or elevator.controller)
                reading = await read_car(address, settings.elevator_watch_timeout_s)
                await self.hub.submit(self.hub.leases.take_reading, elevator.id, reading)
            await asyncio.sleep(settings.elevator_watch_interval_s)
