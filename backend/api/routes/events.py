"""The events stream for browsers and LIMS: a snapshot first, then coalesced frames.

`GET /events` answers with the snapshot (the same model the stream starts with); the
websocket on the same path sends the snapshot, then `EventBatch` frames as the fleet
changes (backend/fleet/events.py). A subscriber that reads slowly gets fewer, larger frames
(or, far behind, a fresh snapshot); it is never dropped.
"""

from __future__ import annotations

import asyncio
import contextlib

from fastapi import APIRouter, Response, WebSocket, WebSocketDisconnect

from backend.api.deps import (
    CurrentUser,
    HubDep,
    client_address,
    refuse_foreign_origin,
    websocket_principal,
)
from backend.api.sockets import CLOSE_UNAUTHORIZED, OpenSockets, serve_until_revoked
from backend.fleet.bus import Gap
from backend.fleet.events import Snapshot
from backend.fleet.hub import FleetHub

router = APIRouter(prefix="/events", tags=["events"])

CLOSE_GOING_AWAY = 1001


@router.get("", response_model=Snapshot)
async def snapshot(hub: HubDep, _: CurrentUser) -> Response:
    """The current picture of the fleet: what the events websocket sends first."""
    text, _position = hub.snapshot_text()
    return Response(text, media_type="application/json")


@router.websocket("")
async def events(websocket: WebSocket) -> None:
    app = websocket.app
    hub: FleetHub = app.state.hub
    if await refuse_foreign_origin(websocket):
        return
    principal = await websocket_principal(websocket)
    await websocket.accept()
    if principal is None:
        websocket.app.state.offenders.failed(client_address(websocket))
        await websocket.close(CLOSE_UNAUTHORIZED, "missing or invalid credential")
        return
    sockets: OpenSockets = app.state.sockets
    with sockets.watch(principal.revocation_keys()) as revoked:
        await serve_until_revoked(websocket, revoked, _subscribe(websocket, hub))


async def _subscribe(websocket: WebSocket, hub: FleetHub) -> None:
    """Send the fleet's frames until the client goes away."""
    sender = asyncio.create_task(_send_frames(websocket, hub))
    try:
        with hub.bus.subscribed():
            await _until_closed(websocket)
    finally:
        sender.cancel()
        with contextlib.suppress(asyncio.CancelledError, Exception):
            await sender


async def _send_frames(websocket: WebSocket, hub: FleetHub) -> None:
    """The snapshot, then every frame of the bus (a new snapshot after a gap)."""
    text, position = hub.snapshot_text()
    await websocket.send_text(text)
    while True:
        try:
            text, position = await hub.bus.next_frame(position)
        except Gap:
            text, position = hub.snapshot_text()
        except EOFError:
            await websocket.close(CLOSE_GOING_AWAY)
            return
        await websocket.send_text(text)


async def _until_closed(websocket: WebSocket) -> None:
    """Read (and ignore) client frames until the client goes away."""
    with contextlib.suppress(WebSocketDisconnect, RuntimeError):
        while True:
            frame = await websocket.receive()
            if frame["type"] == "websocket.disconnect":
                return
