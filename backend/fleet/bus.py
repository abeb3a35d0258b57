"""Events bus for browsers and LIMS: each subscriber gets its own bounded queue."""

from __future__ import annotations

import asyncio
import contextlib
import logging
from typing import Any

log = logging.getLogger(__name__)

Event = dict[str, Any]
_CLOSED: Event = {"type": "_closed"}


class Subscription:
    """One subscriber's queue; a subscriber that falls too far behind is dropped."""

    def __init__(self, maxsize: int) -> None:
        self.queue: asyncio.Queue[Event] = asyncio.Queue(maxsize)
        self.dropped = False

    async def get(self) -> Event | None:
        """The next event, or None once the subscription or bus is closed."""
        event = await self.queue.get()
        return None if event is _CLOSED else event


class EventBus:
    """Publish fleet changes to every subscriber; created and closed in the app lifespan."""

    def __init__(self, maxsize: int = 1000) -> None:
        self._maxsize = maxsize
        self._subscribers: set[Subscription] = set()
        self.closed = False

    def subscribe(self) -> Subscription:
        sub = Subscription(self._maxsize)
        if self.closed:
            sub.queue.put_nowait(_CLOSED)
        else:
            self._subscribers.add(sub)
        return sub

    def unsubscribe(self, sub: Subscription) -> None:
        self._subscribers.discard(sub)

    def publish(self, event: Event) -> None:
        for sub in list(self._subscribers):
            try:
                sub.queue.put_nowait(event)
            except asyncio.QueueFull:
                log.warning("events subscriber too slow; dropping it")
                sub.dropped = True
                self._drop(sub)

    def close(self) -> None:
        self.closed = True
        for sub in list(self._subscribers):
            self._drop(sub)

    def _drop(self, sub: Subscription) -> None:
        self._subscribers.discard(sub)
        while True:
            with contextlib.suppress(asyncio.QueueEmpty):
                sub.queue.get_nowait()
                continue
            break
        sub.queue.put_nowait(_CLOSED)
