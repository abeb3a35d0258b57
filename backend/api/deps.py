"""Dependencies as `Annotated` aliases: sessions, the hub, and who is calling."""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Iterator
from typing import Annotated

from fastapi import Depends, HTTPException, Request, WebSocket, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker
from starlette.requests import HTTPConnection

from backend.api.principals import Principal, Principals
from backend.api.tickets import Tickets
from backend.db.models import RobotRow
from backend.fleet.hub import FleetHub
from backend.fleet.store import StoreFailed
from backend.gateway.rules import CLOSE_FORBIDDEN, bearer_token, is_foreign_origin
from backend.security import sha256_hex
from backend.settings import Settings
from backend.states import Role

_bearer = HTTPBearer(auto_error=False)


# Plain getters are `async def`: FastAPI runs a sync dependency on a worker thread, a
# hop that costs more than the whole request of a fast route.
async def get_sessions(request: Request) -> sessionmaker[Session]:
    return request.app.state.sessions


def get_session(request: Request) -> Iterator[Session]:
    with request.app.state.sessions() as session:
        yield session


async def get_hub(request: Request) -> FleetHub:
    return request.app.state.hub


async def get_settings(request: Request) -> Settings:
    return request.app.state.settings


# A database that is behind longer than this is read as it is (the read stays answered).
SETTLE_WAIT_S = 2.0


async def settle(request: Request) -> None:
    """Wait until everything the hub has recorded is committed: a read of the database then
    shows every change a client could already have seen (an event on the stream, a message
    to a robot, another route's answer), not the state of one batch before it."""
    try:
        async with asyncio.timeout(SETTLE_WAIT_S):
            await request.app.state.hub.store.durable()
    except (TimeoutError, StoreFailed):
        pass


SessionDep = Annotated[Session, Depends(get_session)]
# For routes that read what the hub writes (alerts, job lists, event logs, deliveries).
Settled = Annotated[None, Depends(settle)]
HubDep = Annotated[FleetHub, Depends(get_hub)]
SettingsDep = Annotated[Settings, Depends(get_settings)]


def authenticate_robot(session: Session, token: str | None) -> str | None:
    """The id of the robot whose token this is, if any."""
    if not token:
        return None
    return session.scalar(select(RobotRow.id).where(RobotRow.token_hash == sha256_hex(token)))


def websocket_credential(websocket: WebSocket) -> str | None:
    """The `Authorization: Bearer ...` of a websocket handshake (never a URL's query: URLs
    are logged)."""
    return bearer_token(websocket.headers.get("authorization"))


def foreign_origin(websocket: WebSocket) -> str | None:
    """The `Origin` of a websocket handshake if it is another site's, else None.

    A browser sends the page's origin with every websocket and attaches the site's cookies
    whatever page opened it; a page of another site must not open ours (cross-site
    websocket hijacking). Programs send no Origin. Allowed: the host the request was sent
    to, and `LABFLEET_ALLOWED_ORIGINS` (a proxy that rewrites Host)."""
    origin = websocket.headers.get("origin")
    allowed = websocket.app.state.settings.allowed_origins
    return origin if is_foreign_origin(origin, websocket.headers.get("host", ""), allowed) else None


async def refuse_foreign_origin(websocket: WebSocket) -> bool:
    """Refuse the handshake (HTTP 403; close code 4403 to a test client) of a page of
    another site; True if it was refused."""
    if foreign_origin(websocket) is None:
        return False
    await websocket.close(CLOSE_FORBIDDEN, "foreign origin")
    return True


async def websocket_principal(websocket: WebSocket) -> Principal | None:
    """Who opens a websocket: by its `Authorization` header (programs), or by a ticket
    from `POST /auth/ws-ticket` in `?ticket=` (browsers), which is used up."""
    principals: Principals = websocket.app.state.principals
    credential = websocket_credential(websocket)
    if credential is not None:
        return await principals.resolve(credential)
    tickets: Tickets = websocket.app.state.tickets
    return await principals.resolve_key(tickets.redeem(websocket.query_params.get("ticket")))


def client_address(connection: HTTPConnection) -> str | None:
    """The client's IP address (a trusted proxy's X-Forwarded-For applied), if known."""
    return connection.client.host if connection.client else None


async def get_principal(
    request: Request,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> Principal:
    principals: Principals = request.app.state.principals
    principal = await principals.resolve(credentials.credentials if credentials else None)
    if principal is None and credentials is not None:  # a wrong credential, not a missing one
        request.app.state.offenders.failed(client_address(request))
    if principal is None:
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            "missing or invalid credential",
            headers={"WWW-Authenticate": "Bearer"},
        )
    return principal


def require(role: Role) -> Callable[[Principal], Principal]:
    """A dependency that lets `role` and the roles above it through (else 403)."""

    async def check(principal: Annotated[Principal, Depends(get_principal)]) -> Principal:
        if not principal.role.includes(role):
            raise HTTPException(status.HTTP_403_FORBIDDEN, f"requires the {role.value} role")
        return principal

    return check


CurrentUser = Annotated[Principal, Depends(require(Role.viewer))]
Operator = Annotated[Principal, Depends(require(Role.operator))]
MapEditor = Annotated[Principal, Depends(require(Role.map_editor))]
Admin = Annotated[Principal, Depends(require(Role.admin))]


def get_robot_id(request: Request) -> str:
    """The robot authenticated by its own token (for robot-only HTTP routes)."""
    header = request.headers.get("authorization", "")
    _, _, token = header.partition(" ")
    with request.app.state.sessions() as session:
        robot_id = authenticate_robot(session, token.strip() or None)
    if robot_id is None:
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, "missing or invalid robot token")
    return robot_id


RobotDep = Annotated[str, Depends(get_robot_id)]
