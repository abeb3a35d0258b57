"""Credentials: argon2 passwords, HMAC-signed bearer tokens, API keys and robot tokens.

Bearer (access) tokens for users are `<payload>.<signature>`, both base64url: the payload
is JSON `{"sub": username, "uid": user id, "sid": session id, "exp": unix seconds}` and the
signature is HMAC-SHA256 over it with the server's secret key; they live minutes, and are
valid only while their session (backend.db.models.SessionRow) exists. Refresh tokens
(`lfs_<session>_...`), API keys (`lf_...`), robot tokens (`lfr_...`) and websocket tickets
(`lft_...`) are random, high entropy strings; only their sha256 is stored.
"""

from __future__ import annotations

import base64
import functools
import hashlib
import hmac
import json
import secrets
import time
from pathlib import Path
from typing import Any

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError

API_KEY_PREFIX = "lf_"
ROBOT_TOKEN_PREFIX = "lfr_"
TICKET_PREFIX = "lft_"  # websocket tickets (backend.api.tickets)
REFRESH_TOKEN_PREFIX = "lfs_"  # a login session's refresh token
_hasher = PasswordHasher()


MIN_PASSWORD_LENGTH = 12
MIN_DISTINCT_CHARACTERS = 5


@functools.cache
def common_passwords() -> frozenset[str]:
    """The bundled list of passwords people pick first (backend/common_passwords.txt)."""
    text = (Path(__file__).parent / "common_passwords.txt").read_text()
    return frozenset(
        line.strip().lower() for line in text.splitlines() if line.strip() and line[0] != "#"
    )


def password_problem(password: str, username: str) -> str | None:
    """Which rule of the password policy `password` breaks for user `username`, or None:
    at least 12 characters (5 different), not a common password, not containing the
    username."""
    if len(password) < MIN_PASSWORD_LENGTH:
        return f"the password must be at least {MIN_PASSWORD_LENGTH} characters long"
    if len(set(password)) < MIN_DISTINCT_CHARACTERS:  # "            ", "aaaaaaaaaaaa"
        return f"the password must have at least {MIN_DISTINCT_CHARACTERS} different characters"
    if password.strip().lower() in common_passwords():
        return "the password is one of the most common passwords; choose another"
    if username and username.lower() in password.lower():
        return "the password must not contain the username"
    return None


def hash_password(password: str) -> str:
    return _hasher.hash(password)


def verify_password(password_hash: str, password: str) -> bool:
    try:
        return _hasher.verify(password_hash, password)
    except (VerificationError, InvalidHashError):
        return False


def _b64(data: bytes) -> str:
    return base64.urlsafe_b64encode(data).rstrip(b"=").decode()


def _unb64(text: str) -> bytes:
    return base64.urlsafe_b64decode(text + "=" * (-len(text) % 4))


def issue_token(
    secret_key: str, subject: str, ttl_s: int, now: float | None = None, **claims: str | int
) -> str:
    """A signed bearer token for user `subject`, valid for `ttl_s` seconds, with `claims`
    (a login's tokens name the user id `uid` and the session `sid`)."""
    exp = int((now if now is not None else time.time()) + ttl_s)
    body = {"sub": subject, "exp": exp, **claims}
    payload = _b64(json.dumps(body, separators=(",", ":")).encode())
    signature = hmac.new(secret_key.encode(), payload.encode(), hashlib.sha256).digest()
    return f"{payload}.{_b64(signature)}"


def read_token(
    secret_key: str, token: str, now: float | None = None, audience: str | None = None
) -> dict[str, Any] | None:
    """The claims of a valid, unexpired token meant for `audience` (None: a bearer token
    for the API, which has no `aud`), else None."""
    payload, _, signature = token.partition(".")
    if not payload or not signature:
        return None
    expected = hmac.new(secret_key.encode(), payload.encode(), hashlib.sha256).digest()
    try:
        if not hmac.compare_digest(expected, _unb64(signature)):
            return None
        claims = json.loads(_unb64(payload))
    except (ValueError, TypeError):
        return None
    if not isinstance(claims, dict) or not isinstance(claims.get("sub"), str):
        return None
    exp = claims.get("exp")
    if not isinstance(exp, int) or exp < (now if now is not None else time.time()):
        return None
    if claims.get("aud") != audience:
        return None
    return claims


def new_refresh_token(session_id: str) -> str:
    """`lfs_<session id>_<secret>`: names its session, so a refresh finds it by key."""
    return f"{REFRESH_TOKEN_PREFIX}{session_id}_{secrets.token_urlsafe(32)}"


def refresh_session_id(token: str) -> str | None:
    """The session a refresh token names (its secret is checked against the stored hash)."""
    if not token.startswith(REFRESH_TOKEN_PREFIX):
        return None
    session_id, sep, secret = token[len(REFRESH_TOKEN_PREFIX) :].partition("_")
    return session_id if sep and session_id and secret else None


def new_session_id() -> str:
    return secrets.token_hex(16)  # hex: no "_", which separates it in a refresh token


def sha256_hex(secret: str) -> str:
    return hashlib.sha256(secret.encode()).hexdigest()


def new_api_key() -> str:
    return API_KEY_PREFIX + secrets.token_urlsafe(32)


def new_robot_token(robot_id: str) -> str:
    return f"{ROBOT_TOKEN_PREFIX}{robot_id}_{secrets.token_urlsafe(32)}"


def new_password() -> str:
    """A random password that keeps the policy (16 characters from 96 random bits)."""
    return secrets.token_urlsafe(12)
