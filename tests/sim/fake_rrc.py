"""A small RRC for agent tests: the server side of robot_agent/protocol.py over a websocket.

It welcomes the robot, sends it a map, acknowledges its job events, grants leases when told
to (`auto_grant`), and records every message it receives, in order.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator, Callable
from typing import Any

from websockets.asyncio.server import ServerConnection, serve

from maps.model import Building
from robot_agent import protocol as p

HOST = "127.0.0.1"


class FakeRrc:
    def __init__(self, building: Building, auto_grant: bool = True) -> None:
        self.building = building
        self.auto_grant = auto_grant
        self.received: list[p.Message] = []
        self.ws: ServerConnection | None = None
        self.seq = 0
        self.url = ""
        self._changed = asyncio.Event()

    def next_seq(self) -> int:
        self.seq += 1
        return self.seq

    async def send(self, message: p.Message) -> None:
        assert self.ws is not None, "the robot is not connected"
        await self.ws.send(p.dump(message))

    async def grant(self, elevator_id: str) -> None:
        await self.send(p.LeaseGranted(seq=self.next_seq(), elevator_id=elevator_id))

    async def _handle(self, ws: ServerConnection) -> None:
        self.ws = ws
        async for raw in ws:
            message = p.parse_to_server(raw)
            self.received.append(message)
            self._changed.set()
            if isinstance(message, p.Hello):
                await self.send(p.Welcome(seq=self.next_seq(), robot_id=message.robot_id))
                await self.send(
                    p.MapUpdate(
                        seq=self.next_seq(),
                        map_version=1,
                        building=self.building.model_dump(mode="json"),
                    )
                )
            elif isinstance(message, p.JobEvent):
                await self.send(p.Ack(seq=self.next_seq(), ack_seq=message.seq))
            elif isinstance(message, p.LeaseRequest) and self.auto_grant:
                await self.grant(message.elevator_id)

    async def drop(self) -> None:
        """Close the robot's connection (it reconnects)."""
        if self.ws is not None:
            await self.ws.close()

    # ------------------------------------------------------------- what the robot said

    def of(self, kind: type[Any]) -> list[Any]:
        return [m for m in self.received if isinstance(m, kind)]

    def index_of(self, predicate: Callable[[p.Message], bool]) -> int | None:
        return next((i for i, m in enumerate(self.received) if predicate(m)), None)

    async def wait_for(
        self, predicate: Callable[[p.Message], bool], timeout: float = 15.0
    ) -> p.Message:
        """The first received message (old or new) for which `predicate` holds."""
        async with asyncio.timeout(timeout):
            while True:
                found = next((m for m in self.received if predicate(m)), None)
                if found is not None:
                    return found
                self._changed.clear()
                await self._changed.wait()

    async def reply_to(self, message: p.Message, timeout: float = 5.0) -> p.Message:
        """The robot's ack or error for a hard message the RRC sent."""
        return await self.wait_for(
            lambda m: (
                (isinstance(m, p.Ack) and m.ack_seq == message.seq)
                or (isinstance(m, p.ErrorReply) and m.ref_seq == message.seq)
            ),
            timeout,
        )


@contextlib.asynccontextmanager
async def fake_rrc(building: Building, auto_grant: bool = True) -> AsyncIterator[FakeRrc]:
    rrc = FakeRrc(building, auto_grant)
    async with serve(rrc._handle, HOST, 0) as server:
        port = next(iter(server.sockets)).getsockname()[1]
        rrc.url = f"ws://{HOST}:{port}/api/v1/robots/ws"
        yield rrc
