"""World time: real time scaled by a time factor, so a simulated job runs in seconds."""

from __future__ import annotations

import asyncio
import time


class WorldClock:
    """World seconds = real seconds * `speed`, counted from the clock's creation.

    Every simulated duration (motion, doors, car travel, charging) is in world seconds;
    components wait with `await clock.sleep(world_seconds)`.
    """

    def __init__(self, speed: float = 1.0) -> None:
        if speed <= 0:
            raise ValueError("speed must be positive")
        self.speed = speed
        self._t0 = time.monotonic()

    def now(self) -> float:
        """World seconds since the clock started."""
        return (time.monotonic() - self._t0) * self.speed

    async def sleep(self, world_seconds: float) -> None:
        """Wait `world_seconds` of world time (returns at once for zero or less)."""
        await asyncio.sleep(max(0.0, world_seconds) / self.speed)

    async def sleep_until(self, world_time: float) -> None:
        """Wait until `now()` reaches `world_time`."""
        await self.sleep(world_time - self.now())
