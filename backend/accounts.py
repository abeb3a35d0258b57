"""Users, login sessions, API keys and robot tokens (shared by the REST routes and the CLI)."""

from __future__ import annotations

import hmac
from datetime import UTC, datetime, timedelta

from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from backend.db.models import ApiKeyRow, RobotRow, SessionRow, UserRow
from backend.security import (
    hash_password,
    new_api_key,
    new_refresh_token,
    new_session_id,
    refresh_session_id,
    sha256_hex,
)
from backend.states import Role


def create_user(session: Session, username: str, password: str, role: Role) -> UserRow:
    user = UserRow(username=username, password_hash=hash_password(password), role=role.value)
    session.add(user)
    session.flush()
    return user


def open_session(session: Session, user: UserRow, ttl_s: int) -> tuple[SessionRow, str]:
    """A new login of `user` that lasts `ttl_s` seconds: the row and its refresh token
    (only the token's sha256 is stored). Logins that ended are deleted on the way."""
    now = datetime.now(UTC)
    session.execute(delete(SessionRow).where(SessionRow.expires_at < now))
    session_id = new_session_id()
    refresh = new_refresh_token(session_id)
    row = SessionRow(
        id=session_id,
        user_id=user.id,
        refresh_hash=sha256_hex(refresh),
        created_at=now,
        refreshed_at=now,
        expires_at=now + timedelta(seconds=ttl_s),
    )
    session.add(row)
    session.flush()
    return row, refresh


class RefreshRefused(Exception):
    """A refresh token that opens nothing; `ended` names a session it ended (a token
    traded before, i.e. copied: both holders are logged out)."""

    def __init__(self, ended: str | None = None) -> None:
        super().__init__("invalid or expired refresh token")
        self.ended = ended


def rotate_session(session: Session, refresh_token: str) -> tuple[SessionRow, UserRow, str]:
    """Trade a refresh token for the session's next one (each works once).

    Raises `RefreshRefused` for an unknown or ended session, and for a token of a live
    session that is not its current one: that session is deleted (the caller commits)."""
    session_id = refresh_session_id(refresh_token)
    row = session.get(SessionRow, session_id) if session_id else None
    if row is None:
        raise RefreshRefused()
    now = datetime.now(UTC)
    current = hmac.compare_digest(row.refresh_hash, sha256_hex(refresh_token))
    user = session.get(UserRow, row.user_id)
    if not current or row.expires_at < now or user is None:
        session.delete(row)
        raise RefreshRefused(row.id)
    refresh = new_refresh_token(row.id)
    row.refresh_hash = sha256_hex(refresh)
    row.refreshed_at = now
    return row, user, refresh


def end_sessions(session: Session, user_id: int, keep: str | None = None) -> list[str]:
    """Delete the logins of user `user_id` (but `keep`); the ids of those deleted."""
    ids = [
        sid
        for sid in session.scalars(select(SessionRow.id).where(SessionRow.user_id == user_id))
        if sid != keep
    ]
    if ids:
        session.execute(delete(SessionRow).where(SessionRow.id.in_(ids)))
    return ids


def create_api_key(
    session: Session, name: str, role: Role = Role.operator
) -> tuple[ApiKeyRow, str]:
    """Store a new key's sha256; returns the row and the key itself (never stored)."""
    key = new_api_key()
    row = ApiKeyRow(name=name, prefix=key[:8], key_hash=sha256_hex(key), role=role.value)
    session.add(row)
    session.flush()
    return row, key


def upsert_robot_token(
    session: Session, robot_id: str, token: str, *, name: str = "", charger: str | None = None
) -> RobotRow:
    """Create robot `robot_id` with `token`, or give an existing robot the new token."""
    row = session.get(RobotRow, robot_id)
    if row is None:
        row = RobotRow(
            id=robot_id,
            name=name or robot_id,
            token_hash=sha256_hex(token),
            charger=charger,
            batteries=[],
        )
        session.add(row)
    else:
        row.token_hash = sha256_hex(token)
        row.name = name or row.name
        row.charger = charger or row.charger
    return row
