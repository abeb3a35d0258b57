"""User accounts (admin)."""

from fastapi import APIRouter, HTTPException, Request, Response, status
from sqlalchemy import select
from sqlalchemy.exc import IntegrityError

from backend.accounts import create_user
from backend.api.deps import Admin, SessionDep
from backend.api.responses import errors
from backend.db.models import UserRow
from backend.schemas.admin import User, UserCreate, UserUpdate

router = APIRouter(prefix="/users", tags=["users"])


@router.get("", response_model=list[User])
def list_users(session: SessionDep, _: Admin) -> list[User]:
    return [
        User.model_validate(u) for u in session.scalars(select(UserRow).order_by(UserRow.username))
    ]


@router.post("", response_model=User, status_code=status.HTTP_201_CREATED, responses=errors(409))
def add_user(body: UserCreate, session: SessionDep, _: Admin) -> User:
    try:
        user = create_user(session, body.username, body.password, body.role)
        session.commit()
    except IntegrityError:
        raise HTTPException(status.HTTP_409_CONFLICT, f"user {body.username!r} exists") from None
    return User.model_validate(user)


@router.patch("/{username}", response_model=User, responses=errors(404, 409))
def change_role(
    username: str, body: UserUpdate, request: Request, session: SessionDep, admin: Admin
) -> User:
    """Give a user another role. Their logins stay and carry the new role from their next
    request on; an admin cannot change their own role (so one admin always remains)."""
    if username == admin.name:
        raise HTTPException(status.HTTP_409_CONFLICT, "you cannot change your own role")
    user = session.scalar(select(UserRow).where(UserRow.username == username))
    if user is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no user {username!r}")
    user.role = body.role.value
    session.commit()
    request.app.state.principals.forget_user(user.id)  # cached with the old role
    return User.model_validate(user)


@router.delete("/{username}", status_code=status.HTTP_204_NO_CONTENT, responses=errors(404, 409))
def delete_user(username: str, request: Request, session: SessionDep, admin: Admin) -> Response:
    if username == admin.name:
        raise HTTPException(status.HTTP_409_CONFLICT, "you cannot delete yourself")
    user = session.scalar(select(UserRow).where(UserRow.username == username))
    if user is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no user {username!r}")
    user_id = user.id
    session.delete(user)
    session.commit()
    # Their logins went with them (ON DELETE CASCADE); their open streams close now.
    request.app.state.principals.forget_user(user_id)
    request.app.state.sockets.revoke(("user_id", user_id))
    return Response(status_code=status.HTTP_204_NO_CONTENT)
