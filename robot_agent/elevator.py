"""Elevator handler (paper 3.4, Figure 7c): lease, entry button, door, cabin, panel, ride."""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable
from typing import TYPE_CHECKING

from maps.routing import RideLeg
from robot_agent import protocol as p
from robot_agent.itms import ElevatorRide, Problem

if TYPE_CHECKING:
    from robot_agent.agent import RobotAgent


class ElevatorHandler(ElevatorRide):
    """Rides one elevator leg for the robot of `agent`."""

    def __init__(self, agent: RobotAgent) -> None:
        self.agent = agent
        self._granted: dict[str, asyncio.Event] = {}
        self.queue_position: dict[str, int] = {}

    async def on_lease_granted(self, message: p.LeaseGranted) -> None:
        self._granted.setdefault(message.elevator_id, asyncio.Event()).set()

    async def on_lease_queued(self, message: p.LeaseQueued) -> None:
        self.queue_position[message.elevator_id] = message.position

    async def ride(
        self, leg: RideLeg, job_id: int, report: Callable[[p.Phase], Awaitable[None]]
    ) -> None:
        raise Problem("elevator_failure", "elevator rides are not implemented yet")
