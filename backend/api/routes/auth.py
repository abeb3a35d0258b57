"""Login: username + password -> a signed bearer token."""

from typing import Annotated

from fastapi import APIRouter, HTTPException, Request, status
from fastapi.params import Depends
from sqlalchemy import select

from backend.api.deps import CurrentUser, SessionDep
from backend.db.models import UserRow
from backend.schemas.admin import LoginRequest, Me, TokenResponse
from backend.security import issue_token, verify_password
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
def login(
    request: Request,
    session: SessionDep,
    credentials: Annotated[LoginRequest, Depends(login_form)],
) -> TokenResponse:
    user = session.scalar(select(UserRow).where(UserRow.username == credentials.username))
    if user is None or not verify_password(user.password_hash, credentials.password):
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            "wrong username or password",
            headers={"WWW-Authenticate": "Bearer"},
        )
    ttl = request.app.state.settings.token_ttl_s
    return TokenResponse(
        access_token=issue_token(request.app.state.secret_key, user.username, ttl),
        role=Role(user.role),
        username=user.username,
        expires_in=ttl,
    )


@router.get("/me", response_model=Me)
def me(principal: CurrentUser) -> Me:
    return Me(username=principal.name, role=principal.role, kind=principal.kind)
