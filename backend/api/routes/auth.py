"""Logins: a password opens a session (short access token + rotating refresh token),
refresh and logout, password changes, and websocket tickets."""

import time
from typing import Annotated

from fastapi import APIRouter, HTTPException, Request, Response, status
from fastapi.params import Depends
from sqlalchemy import delete, select
from starlette.concurrency import run_in_threadpool

from backend.accounts import RefreshRefused, end_sessions, open_session, rotate_session
from backend.api.deps import CurrentUser, client_address
from backend.api.principals import Principal
from backend.api.responses import errors
from backend.api.throttle import LoginThrottle, TooManyLogins
from backend.api.tickets import Tickets
from backend.db.models import SessionRow, UserRow
from backend.schemas.admin import (
    LoginRequest,
    Me,
    PasswordChange,
    RefreshRequest,
    TokenResponse,
    WsTicket,
)
from backend.security import (
    hash_password,
    issue_token,
    password_problem,
    refresh_session_id,
    verify_password,
)
from backend.states import Role

router = APIRouter(prefix="/auth", tags=["auth"])


async def login_form(request: Request) -> LoginRequest:
    """Accept the OAuth2 password form or a JSON body."""
    if request.headers.get("content-type", "").startswith("application/json"):
        try:
            return LoginRequest.model_validate(await request.json())
        except ValueError as exc:
            raise HTTPException(422, "expected {username, password}") from exc
    form = await request.form()
    username, password = form.get("username"), form.get("password")
    if not isinstance(username, str) or not isinstance(password, str):
        raise HTTPException(422, "expected form fields username and password")
    return LoginRequest(username=username, password=password)


@router.post("/token", response_model=TokenResponse)
async def login(
    request: Request,
    credentials: Annotated[LoginRequest, Depends(login_form)],
) -> TokenResponse:
    """A login: an access token (minutes) and a refresh token (`POST /auth/refresh`).

    Failed logins are throttled per account and per address (429 with `Retry-After`), and
    an unknown user costs as much time as a wrong password, so names cannot be probed.
    """
    user = await _throttled_check(request, credentials)
    if user is None:
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            "wrong username or password",
            headers={"WWW-Authenticate": "Bearer"},
        )
    return await run_in_threadpool(_log_in, request, user)


async def _throttled_check(request: Request, credentials: LoginRequest) -> UserRow | None:
    """The user if the password is theirs, else None (counted as a failed login); 429 while
    the account or the address is locked out."""
    throttle: LoginThrottle = request.app.state.login_throttle
    address = client_address(request) or "-"
    try:
        throttle.check(credentials.username, address)
        user = await throttle.run_check(lambda: _check_password(request, credentials))
    except TooManyLogins as exc:
        request.app.state.offenders.failed(address)  # guessing on: soon refused at the door
        raise HTTPException(
            status.HTTP_429_TOO_MANY_REQUESTS,
            exc.why,
            headers={"Retry-After": str(exc.retry_after)},
        ) from None
    if user is None:
        throttle.failed(credentials.username, address)
    else:
        throttle.succeeded(credentials.username)
    return user


def _log_in(request: Request, user: UserRow) -> TokenResponse:
    """A new login session of `user` and its first tokens."""
    with request.app.state.sessions.begin() as session:
        row, refresh = open_session(session, user, request.app.state.settings.session_ttl_s)
        return _tokens(request, user, row, refresh)


def _tokens(request: Request, user: UserRow, row: SessionRow, refresh: str) -> TokenResponse:
    settings = request.app.state.settings
    now = time.time()
    access = issue_token(
        request.app.state.secret_key,
        user.username,
        settings.token_ttl_s,
        now,
        uid=user.id,
        sid=row.id,
    )
    return TokenResponse(
        access_token=access,
        role=Role(user.role),
        username=user.username,
        expires_in=settings.token_ttl_s,
        refresh_token=refresh,
        refresh_expires_in=max(0, int(row.expires_at.timestamp() - now)),
    )


def ended(request: Request, session_ids: list[str]) -> None:
    """Sessions `session_ids` are gone: forget them and close their websockets (4401)."""
    for session_id in session_ids:
        request.app.state.principals.forget_session(session_id)
        request.app.state.sockets.revoke(("session", session_id))


@router.post("/refresh", response_model=TokenResponse, responses=errors(401))
def refresh(body: RefreshRequest, request: Request) -> TokenResponse:
    """New tokens for a refresh token, which is used up (the answer has the next one).

    A refresh token used a second time was copied: the login ends for both holders.
    """
    with request.app.state.sessions() as session:
        try:
            row, user, token = rotate_session(session, body.refresh_token)
            session.commit()
        except RefreshRefused as exc:
            session.commit()  # an ended or copied login is deleted
            ended(request, [exc.ended] if exc.ended else [])
            if refresh_session_id(body.refresh_token):  # shaped like ours: a real attempt
                request.app.state.offenders.failed(client_address(request))
            raise HTTPException(
                status.HTTP_401_UNAUTHORIZED,
                "invalid or expired refresh token; log in again",
                headers={"WWW-Authenticate": "Bearer"},
            ) from None
        return _tokens(request, user, row, token)


def _session_of(principal: Principal) -> str:
    if principal.kind != "user":
        raise HTTPException(
            status.HTTP_403_FORBIDDEN, "only a user's login has a session (an admin revokes keys)"
        )
    return principal.key[1]


@router.post("/logout", status_code=status.HTTP_204_NO_CONTENT, responses=errors(403))
def logout(request: Request, principal: CurrentUser) -> Response:
    """End this login: its access and refresh tokens stop working and its websockets close."""
    session_id = _session_of(principal)
    with request.app.state.sessions.begin() as session:
        session.execute(delete(SessionRow).where(SessionRow.id == session_id))
    ended(request, [session_id])
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.post("/password", status_code=status.HTTP_204_NO_CONTENT, responses=errors(403, 429))
async def change_password(
    body: PasswordChange, request: Request, principal: CurrentUser
) -> Response:
    """Change the caller's password (the current one is checked, and throttled as a login);
    the user's other logins end."""
    session_id = _session_of(principal)
    credentials = LoginRequest(username=principal.name, password=body.current_password)
    user = await _throttled_check(request, credentials)
    if user is None:
        raise HTTPException(status.HTTP_403_FORBIDDEN, "the current password is wrong")
    problem = password_problem(body.new_password, principal.name)
    if problem is not None:
        raise HTTPException(
            422, [{"loc": ["body", "new_password"], "msg": problem, "type": "password_policy"}]
        )
    ended(request, await run_in_threadpool(_set_password, request, user.id, body, session_id))
    return Response(status_code=status.HTTP_204_NO_CONTENT)


def _set_password(request: Request, user_id: int, body: PasswordChange, keep: str) -> list[str]:
    with request.app.state.sessions.begin() as session:
        user = session.get(UserRow, user_id)
        if user is not None:
            user.password_hash = hash_password(body.new_password)
        return end_sessions(session, user_id, keep=keep)


# Checked against when the user does not exist, so that takes as long as a wrong password.
_NO_USER_HASH = hash_password("no such user: this hash never matches a real password")


def _check_password(request: Request, credentials: LoginRequest) -> UserRow | None:
    """The user if the password is theirs (runs on a worker thread)."""
    with request.app.state.sessions() as session:
        user = session.scalar(select(UserRow).where(UserRow.username == credentials.username))
    if user is None:
        verify_password(_NO_USER_HASH, credentials.password)
        return None
    return user if verify_password(user.password_hash, credentials.password) else None


@router.post("/ws-ticket", response_model=WsTicket)
async def ws_ticket(request: Request, principal: CurrentUser) -> WsTicket:
    """A ticket for opening one websocket (events) as the caller: `?ticket=...`.

    Browsers cannot put a credential in a websocket's headers, and a URL is logged; the
    ticket is valid for `expires_in` seconds and for one connection only.
    """
    tickets: Tickets = request.app.state.tickets
    return WsTicket(ticket=tickets.issue(principal.key), expires_in=round(tickets.ttl_s))


@router.get("/me", response_model=Me)
def me(principal: CurrentUser) -> Me:
    return Me(username=principal.name, role=principal.role, kind=principal.kind)
