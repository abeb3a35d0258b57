"""Dependencies as `Annotated` aliases: sessions, the hub, and who is calling."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, HTTPException, Request, WebSocket, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from backend.db.models import ApiKeyRow, RobotRow, UserRow
from backend.fleet.hub import FleetHub
from backend.security import API_KEY_PREFIX, read_token, sha256_hex
from backend.states import Role

_bearer = HTTPBearer(auto_error=False)


@dataclass(frozen=True)
class Principal:
    """Who is calling: a user (by token) or a LIMS client (by API key)."""

    name: str
    role: Role
    kind: str  # "user" | "api_key"


def get_sessions(request: Request) -> sessionmaker[Session]:
    return request.app.state.sessions


def get_session(request: Request) -> Iterator[Session]:
    with request.app.state.sessions() as session:
        yield session


def get_hub(request: Request) -> FleetHub:
    return request.app.state.hub


SessionDep = Annotated[Session, Depends(get_session)]
HubDep = Annotated[FleetHub, Depends(get_hub)]


def authenticate(session: Session, secret_key: str, credential: str | None) -> Principal | None:
    """The principal a bearer credential (token or API key) stands for, if any."""
    if not credential:
        return None
    if credential.startswith(API_KEY_PREFIX):
        key = session.scalar(select(ApiKeyRow).where(ApiKeyRow.key_hash == sha256_hex(credential)))
        if key is None or key.revoked_at is not None:
            return None
        return Principal(f"api-key:{key.name}", Role(key.role), "api_key")
    username = read_token(secret_key, credential)
    if username is None:
        return None
    user = session.scalar(select(UserRow).where(UserRow.username == username))
    if user is None:
        return None
    return Principal(user.username, Role(user.role), "user")


def authenticate_robot(session: Session, token: str | None) -> str | None:
    """The id of the robot whose token this is, if any."""
    if not token:
        return None
    return session.scalar(select(RobotRow.id).where(RobotRow.token_hash == sha256_hex(token)))


def websocket_credential(websocket: WebSocket) -> str | None:
    """`Authorization: Bearer ...` or `?token=` of a websocket handshake."""
    header = websocket.headers.get("authorization", "")
    scheme, _, value = header.partition(" ")
    if scheme.lower() == "bearer" and value:
        return value.strip()
    return websocket.query_params.get("token")


def get_principal(
    request: Request,
    session: SessionDep,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> Principal:
    principal = authenticate(
        session, request.app.state.secret_key, credentials.credentials if credentials else None
    )
    if principal is None:
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            "missing or invalid credential",
            headers={"WWW-Authenticate": "Bearer"},
        )
    return principal


def require(role: Role) -> Callable[[Principal], Principal]:
    """A dependency that lets `role` and the roles above it through (else 403)."""

    def check(principal: Annotated[Principal, Depends(get_principal)]) -> Principal:
        if not principal.role.includes(role):
            raise HTTPException(status.HTTP_403_FORBIDDEN, f"requires the {role.value} role")
        return principal

    return check


CurrentUser = Annotated[Principal, Depends(require(Role.viewer))]
Operator = Annotated[Principal, Depends(require(Role.operator))]
MapEditor = Annotated[Principal, Depends(require(Role.map_editor))]
Admin = Annotated[Principal, Depends(require(Role.admin))]


def get_robot_id(request: Request, session: SessionDep) -> str:
    """The robot authenticated by its own token (for robot-only HTTP routes)."""
    header = request.headers.get("authorization", "")
    _, _, token = header.partition(" ")
    robot_id = authenticate_robot(session, token.strip() or None)
    if robot_id is None:
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, "missing or invalid robot token")
    return robot_id


RobotDep = Annotated[str, Depends(get_robot_id)]
