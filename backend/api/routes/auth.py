"""Login: username + password -> a signed bearer token."""

from typing import Annotated

from fastapi import APIRouter, HTTPException, Request, status
from fastapi.params import Depends
from sqlalchemy import select

from backend.api.deps import CurrentUser
from backend.api.throttle import LoginThrottle, TooManyLogins
from backend.api.tickets import Tickets
from backend.db.models import UserRow
from backend.schemas.admin import LoginRequest, Me, TokenResponse, WsTicket
from backend.security import hash_password, issue_token, verify_password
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
    """A bearer token for a user's name and password.

    Failed logins are throttled per account and per address (429 with `Retry-After`), and
    an unknown user costs as much time as a wrong password, so names cannot be probed.
    """
    throttle: LoginThrottle = request.app.state.login_throttle
    address = request.client.host if request.client else "-"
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
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            "wrong username or password",
            headers={"WWW-Authenticate": "Bearer"},
        )
    throttle.succeeded(credentials.username)
    ttl = request.app.state.settings.token_ttl_s
    return TokenResponse(
        access_token=issue_token(request.app.state.secret_key, user.username, ttl),
        role=Role(user.role),
        username=user.username,
        expires_in=ttl,
    )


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
