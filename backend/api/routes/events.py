"""Events websocket for browsers and LIMS: a snapshot first, then every change."""

from __future__ import annotations

import asyncio
import contextlib

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from backend.api.deps import authenticate, websocket_credential
from backend.fleet.hub import FleetHub

router = APIRouter(prefix="/events", tags=["events"])

CLOSE_UNAUTHORIZED = 4401


@router.websocket("")
async def events(websocket: WebSocket) -> None:
    app = websocket.app
    hub: FleetHub = app.state.hub
    with app.state.sessions() as session:
        principal = await asyncio.to_thread(
            authenticate, session, app.state.secret_key, websocket_credential(websocket)
        )
    await websocket.accept()
    if principal is None:
        await websocket.close(CLOSE_UNAUTHORIZED, "missing or invalid credential")
        return
    subscription = hub.bus.subscribe()
    watcher = asyncio.create_task(_until_closed(websocket))
    try:
        await websocket.send_json(await hub.call(hub.snapshot))
        while True:
            getter = asyncio.create_task(subscription.get())
            done, _ = await asyncio.wait({getter, watcher}, return_when=asyncio.FIRST_COMPLETED)
            if watcher in done:
                getter.cancel()
                return
            event = getter.result()
            if event is None:
                with contextlib.suppress(Exception):
                    await websocket.close(1001 if hub.bus.closed else 1008)
                return
            await websocket.send_json(event)
    except (WebSocketDisconnect, RuntimeError):
        return
    finally:
        hub.bus.unsubscribe(subscription)
        watcher.cancel()


async def _until_closed(websocket: WebSocket) -> None:
    """Read (and ignore) client frames until the client goes away."""
    with contextlib.suppress(WebSocketDisconnect, RuntimeError):
        while True:
            frame = await websocket.receive()
            if frame["type"] == "websocket.disconnect":
                return
