"""A simulated elevator: one car, its doors, hall calls, cabin buttons and occupancy.

Paper 3.4: the robot presses the entry (hall) button, watches the door with its ultrasonic
sensor, enters when it is open, presses the destination button on the cabin panel, rides
and leaves. The car serves its stops nearest first; at a stop the doors open
(`door_motion_time`), stay open for the map's `door_time` (longer while held, called again,
or while a robot stands in the doorway — a light curtain), then close. With `door_stuck`
the doors of a stop stay closed at that rate (the stop is then dropped: press again).
Travel takes `travel_time_per_floor` per floor number passed.
"""

from __future__ import annotations

import asyncio
import random
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

from maps.model import Elevator
from robot_agent.sim.clock import WorldClock
from robot_agent.sim.layout import Shaft
from robot_agent.sim.settings import SimSettings

DoorState = Literal["closed", "opening", "open", "closing"]


@dataclass(slots=True)
class Occupancy:
    """Robots inside the car now, and the most that were ever inside at once."""

    inside: set[str] = field(default_factory=set)
    max_ever: int = 0

    def set(self, robot_id: str, is_inside: bool) -> None:
        if is_inside:
            self.inside.add(robot_id)
            self.max_ever = max(self.max_ever, len(self.inside))
        else:
            self.inside.discard(robot_id)


class SimElevator:
    """One car and its doors; `run()` is its control loop (start it as a task)."""

    def __init__(
        self,
        elevator: Elevator,
        shafts: dict[int, Shaft],
        clock: WorldClock,
        settings: SimSettings,
        rng: random.Random,
        doorway_occupied: Callable[[SimElevator], bool] = lambda _: False,
    ) -> None:
        self.elevator = elevator
        self.shafts = shafts
        self.floors = sorted(shafts)
        if not self.floors:
            raise ValueError(f"elevator {elevator.id} serves no floor with an entry node")
        self.clock = clock
        self.settings = settings
        self.rng = rng
        self.doorway_occupied = doorway_occupied
        self.car_floor = self.floors[0]
        self.moving = False
        self.door: DoorState = "closed"
        self.stops: set[int] = set()
        self.hold_until = 0.0
        self.occupancy = Occupancy()
        self.stuck_count = 0
        self.on_arrival: Callable[[int, int], None] = lambda old, new: None
        self._wake = asyncio.Event()

    @property
    def id(self) -> str:
        return self.elevator.id

    @property
    def shaft(self) -> Shaft:
        """The shaft on the floor the car is at (or last passed)."""
        return self.shafts[self.car_floor]

    def label(self, floor: int) -> str:
        """The panel label of a floor (the map's panel profile, button_labels, or the number)."""
        return self.elevator.panel_label(floor)

    def door_passable(self, floor: int) -> bool:
        """Whether a robot may drive through the door on `floor` now."""
        return not self.moving and self.car_floor == floor and self.door == "open"

    def request(self, floor: int) -> None:
        """A hall call or a cabin button for `floor` (raises ValueError if not served)."""
        if floor not in self.shafts:
            raise ValueError(f"elevator {self.id} does not serve floor {floor}")
        self.stops.add(floor)
        self._wake.set()

    def hold(self, seconds: float) -> None:
        """Keep the doors open for `seconds` more (opens them if the car stands here closed)."""
        self.hold_until = max(self.hold_until, self.clock.now() + seconds)
        if not self.moving and self.door in ("closed", "closing"):
            self.stops.add(self.car_floor)
        self._wake.set()

    async def run(self) -> None:
        """Serve stops forever: travel to the nearest, open, dwell, close."""
        while True:
            if not self.stops:
                self._wake.clear()
                await self._wake.wait()
                continue
            target = min(self.stops, key=lambda f: (abs(f - self.car_floor), f))
            if target != self.car_floor:
                await self._travel(target)
            self.stops.discard(target)
            await self._door_cycle()

    async def _travel(self, target: int) -> None:
        self.moving = True
        # The served floors between here and the target, in travel order.
        up = target > self.car_floor
        passed = [
            f
            for f in self.floors
            if (self.car_floor < f <= target if up else target <= f < self.car_floor)
        ]
        for floor in passed if up else reversed(passed):
            await self.clock.sleep(
                abs(floor - self.car_floor) * self.elevator.travel_time_per_floor
            )
            old, self.car_floor = self.car_floor, floor
            self.on_arrival(old, floor)  # riders change floor with the car
        self.moving = False

    async def _door_cycle(self) -> None:
        if self.rng.random() < self.settings.door_stuck:
            self.stuck_count += 1  # the door sticks closed; this stop is lost
            return
        while True:
            self.door = "opening"
            await self.clock.sleep(self.settings.door_motion_time)
            self.door = "open"
            until = self.clock.now() + self.elevator.door_time
            while True:
                if self.car_floor in self.stops:  # called again while open: stay open
                    self.stops.discard(self.car_floor)
                    until = self.clock.now() + self.elevator.door_time
                now = self.clock.now()
                if now >= max(until, self.hold_until) and not self.doorway_occupied(self):
                    break
                await self.clock.sleep(self.settings.poll)
            self.door = "closing"
            end = self.clock.now() + self.settings.door_motion_time
            reopened = False
            while self.clock.now() < end:
                if self.doorway_occupied(self) or self.car_floor in self.stops:
                    self.stops.discard(self.car_floor)
                    reopened = True
                    break
                await self.clock.sleep(min(self.settings.poll, end - self.clock.now()))
            if not reopened:
                self.door = "closed"
                return
