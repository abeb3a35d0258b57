"""The robot websocket: one per robot, authenticated by the robot's own token.

Close codes as `backend.gateway.rules` says (4401 bad token, 4403 no hello from this
token's robot, 4408 silent, 1009 oversized frame). Every message is parsed with
`robot_agent.protocol`; a bad one gets an `error` reply and the connection stays up.
`labfleet serve` with `LABFLEET_ROBOT_GATEWAY_PROCESSES` > 0 hands robot connections to
gateway processes before this route sees them (`backend.gateway`); this route serves the
others (behind a trusted proxy, in-process test clients, while no gateway runs).

Tokens are checked against the hub's memory (no database, no thread), so connections with
bad tokens cost almost nothing. State reports go to the hub's per-robot slot (newest wins);
other messages queue on the hub, at most `MESSAGES_PER_S` a second per robot.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from backend.api.deps import client_address, refuse_foreign_origin, websocket_credential
from backend.fleet.hub import Connection, FleetHub
from backend.gateway.rules import (
    CLOSE_FORBIDDEN,
    CLOSE_UNAUTHORIZED,
    HELLO_TIMEOUT_S,
    MessageBudget,
    error_text,
    hello_problem,
)
from backend.security import sha256_hex
from robot_agent import protocol as p

router = APIRouter(prefix="/robots", tags=["robots"])
log = logging.getLogger(__name__)


async def _receive(websocket: WebSocket) -> str | bytes:
    """The next text or binary frame; raises WebSocketDisconnect when the robot leaves."""
    frame = await websocket.receive()
    if frame["type"] == "websocket.disconnect":
        raise WebSocketDisconnect(frame.get("code", 1000))
    return frame.get("text") if frame.get("text") is not None else frame.get("bytes") or b""


@router.websocket("/ws")
async def robot_socket(websocket: WebSocket) -> None:
    hub: FleetHub = websocket.app.state.hub
    if await refuse_foreign_origin(websocket):
        return
    token = websocket_credential(websocket)
    robot_id = await hub.authenticate_robot(token)
    await websocket.accept()
    if robot_id is None:
        websocket.app.state.offenders.failed(client_address(websocket))
        await websocket.close(CLOSE_UNAUTHORIZED, "missing or invalid robot token")
        return
    try:
        hello = await _hello(websocket, robot_id)
    except WebSocketDisconnect:
        return
    if hello is None:
        return
    conn = Connection(
        robot_id=robot_id, ip=client_address(websocket), token_hash=sha256_hex(token or "")
    )
    writer = asyncio.create_task(_write(websocket, conn))
    try:
        await hub.call(hub.robot_connected, conn, hello)
        await _read(websocket, hub, conn)
    except WebSocketDisconnect:
        pass
    finally:
        with contextlib.suppress(Exception):
            await hub.submit(hub.robot_disconnected, conn)
        conn.close()
        writer.cancel()
        with contextlib.suppress(asyncio.CancelledError, Exception):
            await writer


async def _hello(websocket: WebSocket, robot_id: str) -> p.Hello | None:
    """Wait for the first message; it must be this robot's hello (else close 4403)."""
    try:
        raw = await asyncio.wait_for(_receive(websocket), HELLO_TIMEOUT_S)
    except TimeoutError:
        await websocket.close(CLOSE_FORBIDDEN, "no hello")
        return None
    try:
        message = p.parse_to_server(raw)
    except p.ProtocolError as exc:
        await websocket.send_text(error_text(exc.code, exc.message, exc.ref_seq))
        await websocket.close(CLOSE_FORBIDDEN, "first message must be hello")
        return None
    problem = hello_problem(message, robot_id)
    if problem is not None:
        code, text, reason = problem
        await websocket.send_text(error_text(code, text, message.seq))
        await websocket.close(CLOSE_FORBIDDEN, reason)
        return None
    assert isinstance(message, p.Hello)
    return message


async def _read(websocket: WebSocket, hub: FleetHub, conn: Connection) -> None:
    loop = asyncio.get_running_loop()
    budget = MessageBudget(loop.time())
    while True:
        raw = await _receive(websocket)
        conn.last_heard = loop.time()  # the loop's clock is time.monotonic
        try:
            message = p.parse_to_server(raw)
        except p.ProtocolError as exc:
            log.info("robot %s sent a bad message: %s", conn.robot_id, exc.message)
            conn.outbox.put_nowait(error_text(exc.code, exc.message, exc.ref_seq))
            continue
        if isinstance(message, p.State):
            hub.state_report(conn, message)
            continue
        if not budget.take(loop.time()):
            conn.outbox.put_nowait(
                error_text("rate_limited", f"more than {budget.per_s:g} messages/s", message.seq)
            )
            continue
        await hub.submit(hub.on_message, message, conn)


async def _write(websocket: WebSocket, conn: Connection) -> None:
    """Drain the connection's outbox; `None` means close."""
    while True:
        text = await conn.outbox.get()
        if text is None:
            with contextlib.suppress(Exception):
                await websocket.close(conn.close_code, conn.close_reason)
            return
        await websocket.send_text(text)
