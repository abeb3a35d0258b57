"""Creating users, API keys and robot tokens (shared by the REST routes and the CLI)."""

from __future__ import annotations

from sqlalchemy.orm import Session

from backend.db.models import ApiKeyRow, RobotRow, UserRow
from backend.security import hash_password, new_api_key, sha256_hex
from backend.states import Role


def create_user(session: Session, username: str, password: str, role: Role) -> UserRow:
    user = UserRow(username=username, password_hash=hash_password(password), role=role.value)
    session.add(user)
    session.flush()
    return user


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
