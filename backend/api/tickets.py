"""Websocket tickets: how a browser opens a websocket without a credential in the URL.

Browsers cannot set headers on a websocket, and URLs end up in access logs, proxy logs and
browser history. So the web app asks `POST /auth/ws-ticket` (with its bearer token, in a
header) for a ticket and opens `/events?ticket=...`: a random string, valid `ttl_s`
seconds and once. The server keeps only its sha256 and which credential it stands for
(the principal's key, looked up again when the ticket is used, so a credential revoked in
between is refused).
"""

from __future__ import annotations

import secrets
import time
from collections.abc import Callable

from backend.api.principals import Key
from backend.security import TICKET_PREFIX, sha256_hex


class Tickets:
    """Open tickets in memory: sha256(ticket) -> (deadline, principal key)."""

    def __init__(
        self,
        ttl_s: float = 30.0,
        max_open: int = 10_000,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.ttl_s = ttl_s
        self.max_open = max_open
        self.clock = clock
        self._open: dict[str, tuple[float, Key]] = {}

    def issue(self, key: Key) -> str:
        """A new ticket for the credential `key`, valid `ttl_s` seconds, once."""
        now = self.clock()
        if len(self._open) >= self.max_open:
            self._open = {h: t for h, t in self._open.items() if t[0] > now}
            while len(self._open) >= self.max_open:  # still full: the oldest go
                del self._open[next(iter(self._open))]
        ticket = TICKET_PREFIX + secrets.token_urlsafe(24)
        self._open[sha256_hex(ticket)] = (now + self.ttl_s, key)
        return ticket

    def redeem(self, ticket: str | None) -> Key | None:
        """The credential key of an open ticket, which is used up; None if unknown or late."""
        if not ticket:
            return None
        entry = self._open.pop(sha256_hex(ticket), None)
        if entry is None or entry[0] < self.clock():
            return None
        return entry[1]
