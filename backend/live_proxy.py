"""Serve the live 3D view same-origin under `/live/` by proxying to viser's own port,
to users logged in to the web app only.

The view is an iframe (and a tab): neither can send the app's bearer token. The app opens
`/live/?ticket=...` (a single-use ticket of `POST /auth/ws-ticket`); the server trades the
ticket for a cookie `labfleet_live` (HttpOnly, SameSite=Strict, path /live) holding a token
made for the live view only (`aud` "live", bound to the login's session) and sends the
browser on to `/live/`. Every page, asset and the websocket then need that cookie, and its
login: logging out closes the view's websocket (4401) and the next request is 401. The
websocket refuses pages of other sites (Origin) like every websocket of the server.
"""

from __future__ import annotations

import asyncio
import contextlib
from urllib.parse import urlencode

import httpx
import websockets
from fastapi import APIRouter, Request, WebSocket, WebSocketDisconnect
from fastapi.responses import RedirectResponse, Response

from backend.api.deps import refuse_foreign_origin
from backend.api.principals import Principal, Principals
from backend.api.sockets import CLOSE_UNAUTHORIZED, OpenSockets, serve_until_revoked
from backend.api.tickets import Tickets
from backend.security import issue_token

router = APIRouter(tags=["live view"])

COOKIE = "labfleet_live"
AUDIENCE = "live"
NO_SESSION = (
    "<!doctype html><title>Live view</title><p>Log in to the LabFleet web app and open its "
    "Live page to see the live view.</p>"
)

HOP_HEADERS = {"content-encoding", "content-length", "transfer-encoding", "connection"}


def _viser_port(app: object) -> int | None:
    live_view = getattr(app.state, "live_view", None)  # type: ignore[attr-defined]
    return live_view.port if live_view is not None and live_view.server is not None else None


@router.get("/live", include_in_schema=False)
def live_root() -> RedirectResponse:
    return RedirectResponse("/live/")


async def _viewer(connection: Request | WebSocket) -> Principal | None:
    """The logged-in user the live view's cookie stands for (any role sees the view)."""
    principals: Principals = connection.app.state.principals
    return await principals.resolve(connection.cookies.get(COOKIE), audience=AUDIENCE)


async def _trade_ticket(request: Request, path: str, ticket: str) -> Response:
    """`?ticket=` of a login: the live view's cookie, and the same page without the ticket."""
    tickets: Tickets = request.app.state.tickets
    principals: Principals = request.app.state.principals
    principal = await principals.resolve_key(tickets.redeem(ticket))
    if principal is None or principal.kind != "user":
        return Response(NO_SESSION, status_code=401, media_type="text/html")
    settings = request.app.state.settings
    cookie = issue_token(
        request.app.state.secret_key,
        principal.name,
        settings.session_ttl_s,
        aud=AUDIENCE,
        uid=principal.user_id or 0,
        sid=principal.key[1],
    )
    query = urlencode([(k, v) for k, v in request.query_params.multi_items() if k != "ticket"])
    response = RedirectResponse(f"/live/{path}" + (f"?{query}" if query else ""), 303)
    response.set_cookie(
        COOKIE,
        cookie,
        max_age=settings.session_ttl_s,
        path="/live",
        httponly=True,
        samesite="strict",
        secure=request.url.scheme == "https",
    )
    return response


@router.get("/live/{path:path}", include_in_schema=False)
async def live_http(path: str, request: Request) -> Response:
    """The viser client (index.html and assets), for a logged-in user."""
    ticket = request.query_params.get("ticket")
    if ticket is not None:
        return await _trade_ticket(request, path, ticket)
    if await _viewer(request) is None:
        return Response(NO_SESSION, status_code=401, media_type="text/html")
    port = _viser_port(request.app)
    if port is None:
        return Response("live view is not running", status_code=503)
    async with httpx.AsyncClient() as client:
        upstream = await client.get(
            f"http://127.0.0.1:{port}/{path}", params=request.query_params, timeout=30
        )  # no cookie or credential goes to viser
    headers = {k: v for k, v in upstream.headers.items() if k.lower() not in HOP_HEADERS}
    return Response(upstream.content, status_code=upstream.status_code, headers=headers)


@router.websocket("/live")
@router.websocket("/live/")
async def live_socket(websocket: WebSocket) -> None:
    """Pump frames both ways between a logged-in browser and viser's websocket, until the
    browser leaves or its login ends (4401)."""
    if await refuse_foreign_origin(websocket):
        return
    principal = await _viewer(websocket)
    if principal is None:
        await websocket.accept()
        await websocket.close(CLOSE_UNAUTHORIZED, "log in to the web app first")
        return
    port = _viser_port(websocket.app)
    if port is None:
        await websocket.close(1013)
        return
    sockets: OpenSockets = websocket.app.state.sockets
    with sockets.watch(principal.revocation_keys()) as revoked:
        await serve_until_revoked(websocket, revoked, _pump(websocket, port))


async def _pump(websocket: WebSocket, port: int) -> None:
    """Accept with viser's subprotocol and copy frames both ways until either side ends."""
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
