"""Serve the live 3D view same-origin under `/live/` by proxying to viser's own port."""

from __future__ import annotations

import asyncio
import contextlib

import httpx
import websockets
from fastapi import APIRouter, Request, WebSocket, WebSocketDisconnect
from fastapi.responses import RedirectResponse, Response

router = APIRouter(tags=["live view"])

HOP_HEADERS = {"content-encoding", "content-length", "transfer-encoding", "connection"}


def _viser_port(app: object) -> int | None:
    live_view = getattr(app.state, "live_view", None)  # type: ignore[attr-defined]
    return live_view.port if live_view is not None and live_view.server is not None else None


@router.get("/live", include_in_schema=False)
def live_root() -> RedirectResponse:
    return RedirectResponse("/live/")


@router.get("/live/{path:path}", include_in_schema=False)
async def live_http(path: str, request: Request) -> Response:
    """The viser client (index.html and assets)."""
    port = _viser_port(request.app)
    if port is None:
        return Response("live view is not running", status_code=503)
    async with httpx.AsyncClient() as client:
        upstream = await client.get(
            f"http://127.0.0.1:{port}/{path}", params=request.query_params, timeout=30
        )
    headers = {k: v for k, v in upstream.headers.items() if k.lower() not in HOP_HEADERS}
    return Response(upstream.content, status_code=upstream.status_code, headers=headers)


@router.websocket("/live")
@router.websocket("/live/")
async def live_socket(websocket: WebSocket) -> None:
    """Pump frames both ways between the browser and viser's websocket."""
    port = _viser_port(websocket.app)
    if port is None:
        await websocket.close(1013)
        return
    offered = [
        p.strip()
        for p in websocket.headers.get("sec-websocket-protocol", "").split(",")
        if p.strip()
    ]
    async with websockets.connect(
        f"ws://127.0.0.1:{port}", subprotocols=offered or None, max_size=None
    ) as upstream:
        await websocket.accept(subprotocol=upstream.subprotocol)

        async def down() -> None:
            async for message in upstream:
                if isinstance(message, bytes):
                    await websocket.send_bytes(message)
                else:
                    await websocket.send_text(message)

        async def up() -> None:
            while True:
                frame = await websocket.receive()
                if frame["type"] == "websocket.disconnect":
                    return
                data = frame.get("bytes") if frame.get("bytes") is not None else frame.get("text")
                if data is not None:
                    await upstream.send(data)

        tasks = [asyncio.create_task(down()), asyncio.create_task(up())]
        try:
            await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        except WebSocketDisconnect:
            pass
        finally:
            for task in tasks:
                task.cancel()
            for task in tasks:
                with contextlib.suppress(BaseException):
                    await task
    with contextlib.suppress(Exception):
        await websocket.close()
