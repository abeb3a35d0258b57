"""The events bus for browsers and LIMS: coalesced frames, serialised once, none dropped.

Publishers say that an entity changed (`changed(key, render)`: a robot, a job, an alert,
an elevator, the map); the bus keeps only the newest change per entity (latest wins: every
event carries the entity's whole state). Every `interval_s` the changes so far become one
frame, `{"type": "events", "events": [...]}` (backend/fleet/events.py), rendered once and
shared by all subscribers. A subscriber that is behind gets the frames it missed merged into
one (fewer, larger frames); one that is behind by more than the bus keeps gets a fresh
snapshot first. A slow subscriber is never dropped.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

Key = tuple[str, Any]  # ("robot", "1A"), ("job", 7), ...
# Sending a frame costs each subscriber's websocket a write: with many subscribers frames
# come less often (each then carries more), so fan-out stays a bounded share of the loop.
PER_SUBSCRIBER_S = 0.0005
Render = Callable[[], str]  # the event object as JSON, rendered at frame time


@dataclass(frozen=True, slots=True)
class Frame:
    index: int
    parts: dict[Key, str]
    text: str


def frame_text(parts: dict[Key, str]) -> str:
    return '{"type":"events","events":[' + ",".join(parts.values()) + "]}"


class Gap(Exception):
    """The subscriber fell behind further than the bus remembers: resend a snapshot."""


class EventBus:
    """Coalesces fleet changes into frames; created and closed in the app lifespan."""

    def __init__(self, interval_s: float = 0.02, keep_frames: int = 100) -> None:
        self.interval_s = interval_s
        self._pending: dict[Key, Render] = {}
        self._frames: deque[Frame] = deque(maxlen=keep_frames)
        self._next_index = 0
        self._new_frame = asyncio.Event()
        self._task: asyncio.Task[None] | None = None
        self.closed = False
        self.subscribers = 0  # while `subscribed`; spaces frames out (PER_SUBSCRIBER_S)

    # ------------------------------------------------------------ publishing

    def changed(self, key: Key, render: Render) -> None:
        """Entity `key` changed; `render()` gives its event when the next frame is made."""
        self._pending[key] = render

    @contextlib.contextmanager
    def subscribed(self) -> Iterator[None]:
        """Count a subscriber for as long as the block runs."""
        self.subscribers += 1
        try:
            yield
        finally:
            self.subscribers -= 1

    def start(self) -> None:
        self._task = asyncio.create_task(self._run(), name="events-bus")

    async def close(self) -> None:
        self.closed = True
        self._new_frame.set()
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task

    async def _run(self) -> None:
        while True:
            await asyncio.sleep(max(self.interval_s, self.subscribers * PER_SUBSCRIBER_S))
            self.flush()

    def flush(self) -> None:
        """Make a frame of the changes so far (nothing when there are none)."""
        if not self._pending:
            return
        pending, self._pending = self._pending, {}
        parts = {key: render() for key, render in pending.items()}
        self._frames.append(Frame(self._next_index, parts, frame_text(parts)))
        self._next_index += 1
        # Wake every waiting subscriber once, then start a new generation.
        event, self._new_frame = self._new_frame, asyncio.Event()
        event.set()

    # ------------------------------------------------------------ subscribing

    @property
    def position(self) -> int:
        """The index of the next frame: a new subscriber starts here after its snapshot."""
        return self._next_index

    def retains(self, position: int) -> bool:
        """Whether the frames from `position` on are all still here."""
        first = self._frames[0].index if self._frames else self._next_index
        return position >= first

    async def next_frame(self, position: int) -> tuple[str, int]:
        """The frame text from `position` on (missed frames merged) and the next position.

        Waits while there is nothing new; raises `Gap` when frames from `position` are
        gone, and `EOFError` once the bus is closed.
        """
        while position >= self._next_index:
            if self.closed:
                raise EOFError
            await self._new_frame.wait()
        if self.closed:
            raise EOFError
        if not self.retains(position):
            raise Gap
        missed = [frame for frame in self._frames if frame.index >= position]
        if len(missed) == 1:
            return missed[0].text, self._next_index
        merged: dict[Key, str] = {}
        for frame in missed:
            merged.update(frame.parts)
        return frame_text(merged), self._next_index
