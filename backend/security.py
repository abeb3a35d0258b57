"""Credentials: argon2 passwords, HMAC-signed bearer tokens, API keys and robot tokens.

Bearer tokens for users are `<payload>.<signature>`, both base64url: the payload is JSON
`{"sub": username, "exp": unix seconds}` and the signature is HMAC-SHA256 over it with the
server's secret key. API keys (`lf_...`) and robot tokens (`lfr_...`) are random, high
entropy strings; only their sha256 is stored.
"""

from __future__ import annotations

import base64
import hashlib
import hmac
import json
import secrets
import time

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError

API_KEY_PREFIX = "lf_"
ROBOT_TOKEN_PREFIX = "lfr_"
TICKET_PREFIX = "lft_"  # websocket tickets (backend.api.tickets)
_hasher = PasswordHasher()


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


def issue_token(secret_key: str, subject: str, ttl_s: int, now: float | None = None) -> str:
    """A signed bearer token for user `subject`, valid for `ttl_s` seconds."""
    exp = int((now if now is not None else time.time()) + ttl_s)
    payload = _b64(json.dumps({"sub": subject, "exp": exp}, separators=(",", ":")).encode())
    signature = hmac.new(secret_key.encode(), payload.encode(), hashlib.sha256).digest()
    return f"{payload}.{_b64(signature)}"


def read_token(secret_key: str, token: str, now: float | None = None) -> str | None:
    """The subject of a valid, unexpired token, else None."""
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
    return claims["sub"]


def sha256_hex(secret: str) -> str:
    return hashlib.sha256(secret.encode()).hexdigest()


def new_api_key() -> str:
    return API_KEY_PREFIX + secrets.token_urlsafe(32)


def new_robot_token(robot_id: str) -> str:
    return f"{ROBOT_TOKEN_PREFIX}{robot_id}_{secrets.token_urlsafe(32)}"


def new_password() -> str:
    return secrets.token_urlsafe(12)
