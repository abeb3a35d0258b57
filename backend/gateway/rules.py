"""Rules of the robot socket that the in-process route and the gateway share.

Close codes: 4401 no or bad token; 4403 first message not a `hello` from this token's
robot; 4408 nothing received for `LABFLEET_ROBOT_HEARTBEAT_TIMEOUT_S`; 1009 a frame larger
than `MAX_FRAME_BYTES` (smaller oversized messages get an `error` reply instead).
This module imports only the wire protocol: the gateway process loads nothing else.
"""

from __future__ import annotations

import contextlib
import ipaddress
from urllib.parse import urlsplit

from robot_agent import protocol as p

ROBOT_SOCKET_PATH = "/api/v1/robots/ws"
CLOSE_UNAUTHORIZED = 4401
CLOSE_FORBIDDEN = 4403
HELLO_TIMEOUT_S = 10.0
MESSAGES_PER_S = 200.0  # non-state messages per robot; more get a `rate_limited` error
MAX_FRAME_BYTES = 4 * 1024 * 1024  # uvicorn's ws_max_size in `labfleet serve`


def error_text(code: str, message: str, ref_seq: int | None = None) -> str:
    return p.dump(p.ErrorReply(seq=0, code=code, message=message, ref_seq=ref_seq))


def bearer_token(authorization: str | None) -> str | None:
    """The token of an `Authorization: Bearer ...` header (never a URL's query: URLs are
    logged)."""
    scheme, _, value = (authorization or "").partition(" ")
    if scheme.lower() == "bearer" and value:
        return value.strip()
    return None


def is_foreign_origin(origin: str | None, host: str, allowed: list[str]) -> bool:
    """Whether a handshake's `Origin` is another site's (cross-site websocket hijacking).

    Programs send no Origin. Allowed: the host the request was sent to, and
    `LABFLEET_ALLOWED_ORIGINS` (a proxy that rewrites Host)."""
    if origin is None:
        return False
    return not (origin in allowed or (host and urlsplit(origin).netloc == host))


def forwarded_client(peer: str, forwarded_for: str | None, trusted: list[str]) -> str:
    """The client's address as uvicorn's proxy headers give it (`forwarded_allow_ips`:
    addresses, networks, "*"): a trusted proxy's `X-Forwarded-For`, the nearest entry that
    is not itself a trusted proxy."""
    if not forwarded_for or not _is_trusted(peer, trusted):
        return peer
    hosts = [host.strip() for host in forwarded_for.split(",")]
    if "*" in trusted:
        return hosts[0]
    return next((host for host in reversed(hosts) if not _is_trusted(host, trusted)), hosts[0])


def _is_trusted(host: str, trusted: list[str]) -> bool:
    if "*" in trusted or host in trusted:
        return True
    try:
        address = ipaddress.ip_address(host)
    except ValueError:
        return False
    for entry in trusted:
        if "/" in entry:
            with contextlib.suppress(ValueError):
                if address in ipaddress.ip_network(entry, strict=False):
                    return True
    return False


def hello_problem(message: p.Message, robot_id: str) -> tuple[str, str, str] | None:
    """(error code, error text, close reason) of why `message` cannot open `robot_id`'s
    session, or None when it is that robot's hello."""
    if not isinstance(message, p.Hello):
        return "hello_expected", "first message must be hello", "first message must be hello"
    if message.robot_id != robot_id:
        text = f"this token belongs to {robot_id}, not {message.robot_id}"
        return "wrong_robot", text, "token is for another robot"
    return None


class MessageBudget:
    """A token bucket of `MESSAGES_PER_S` non-state messages per robot (burst as large)."""

    def __init__(self, now: float, per_s: float = MESSAGES_PER_S) -> None:
        self.per_s = per_s
        self._budget = per_s
        self._last = now

    def take(self, now: float) -> bool:
        """Whether one more message may pass at time `now` (monotonic seconds)."""
        self._budget = min(self.per_s, self._budget + (now - self._last) * self.per_s)
        self._last = now
        if self._budget < 1:
            return False
        self._budget -= 1
        return True
