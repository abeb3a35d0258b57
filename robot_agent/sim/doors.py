"""Automatic doors on paths (`maps.model.Door`).

A door is closed by default. A door with a `controller` in the map opens only on its
controller's `OPEN` (the MFS controls automated doors, paper 2) and stays open for
`door_hold` world seconds, longer while a robot stands in it. A door without a controller
opens by itself when a robot on its floor comes within `auto_door_range` of it (a motion
sensor) and closes when none has been near for a moment. Opening and closing take
`door_motion_time`; a robot can pass only a fully open door. Faults for tests: a controlled
door may start opening only `door_open_delay` after OPEN, and `stuck_doors` never open.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable

from robot_agent.sim.clock import WorldClock
from robot_agent.sim.elevator import DoorState
from robot_agent.sim.layout import DoorPlace
from robot_agent.sim.settings import SimSettings


class SimDoor:
    """One automatic door; `run()` is its control loop (start it as a task)."""

    def __init__(
        self,
        place: DoorPlace,
        clock: WorldClock,
        settings: SimSettings,
        robot_near: Callable[[SimDoor, float], bool] = lambda _door, _range: False,
    ) -> None:
        self.place = place
        self.clock = clock
        self.settings = settings
        self.robot_near = robot_near
        self._state: DoorState = "closed"
        self._moving_until = 0.0
        self.open_until = 0.0
        self.open_from = 0.0
        self._wake = asyncio.Event()

    @property
    def id(self) -> str:
        return self.place.door.id

    @property
    def state(self) -> DoorState:
        """The door's state now; an opening door is open the moment its motion time is over
        (not when its loop next wakes), so a robot arriving then is not stopped."""
        if self._state == "opening" and self.clock.now() >= self._moving_until:
            return "open"
        if self._state == "closing" and self.clock.now() >= self._moving_until:
            return "closed"
        return self._state

    def _begin(self, state: DoorState) -> None:
        self._state = state
        self._moving_until = self.clock.now() + self.settings.door_motion_time

    @property
    def controlled(self) -> bool:
        return self.place.door.controller is not None

    @property
    def stuck(self) -> bool:
        """A door that never opens (`SimSettings.stuck_doors`: a broken drive)."""
        return self.id in self.settings.stuck_doors

    def open(self) -> None:
        """A controller's OPEN: open after `door_open_delay`, then stay open for `door_hold`."""
        now = self.clock.now()
        if now >= self.open_until:
            self.open_from = now + self.settings.door_open_delay
        self.open_until = max(
            self.open_until, now + self.settings.door_open_delay + self.settings.door_hold
        )
        self._wake.set()

    def _wanted_open(self) -> bool:
        if self.stuck:
            return False
        if self.robot_near(self, self.settings.robot_radius):  # someone in the doorway
            return True
        if self.controlled:
            return self.open_from <= self.clock.now() < self.open_until
        return self.robot_near(self, self.settings.auto_door_range)

    async def run(self) -> None:
        """Open when wanted, close when not; controlled doors sleep until OPEN."""
        s = self.settings
        while True:
            if not self._wanted_open():
                if self.controlled and self.state == "closed":
                    if self.clock.now() < self.open_until:  # opening after its delay
                        await self.clock.sleep(s.poll)
                        continue
                    self._wake.clear()
                    await self._wake.wait()
                    continue
                await self.clock.sleep(s.poll)
                continue
            self._begin("opening")
            await self.clock.sleep(s.door_motion_time)
            self._state = "open"
            while self._wanted_open():
                await self.clock.sleep(s.poll)
            self._begin("closing")
            end = self._moving_until
            while self.clock.now() < end and not self._wanted_open():
                await self.clock.sleep(min(s.poll, end - self.clock.now()))
            if self.clock.now() >= end:
                self._state = "closed"
