"""Creating users and API keys (shared by the REST routes and the CLI)."""

from __future__ import annotations

from sqlalchemy.orm import Session

from backend.db.models import ApiKeyRow, UserRow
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
