"""Who a bearer credential stands for: a user's login (signed token) or a LIMS client (API key).

A user's access token names its login session (`sid`) and user id (`uid`); it stands for
the user only while that session exists and belongs to that user id, so logout, a
password change or deleting the user ends it, and a user created again under the same name
(a new id) never revives it. `Principals` remembers each answer for `ttl_s` seconds, so a
request costs an HMAC check and a dictionary lookup, not a database query (an answer past
half its life is looked up again in the background, so a busy client never waits for one);
the routes that end sessions and keys tell it to forget at once (`forget_session`,
`forget_user`, `forget_key`), and the short lifetime covers changes made outside the server
(the CLI).
Only found principals are remembered, at most `max_entries`.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections import OrderedDict
from dataclasses import dataclass
from datetime import UTC, datetime

from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker
from starlette.concurrency import run_in_threadpool

from backend.db.models import ApiKeyRow, SessionRow, UserRow
from backend.security import API_KEY_PREFIX, read_token, sha256_hex
from backend.states import Role

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Principal:
    """Who is calling: a user (by token) or a LIMS client (by API key)."""

    name: str
    role: Role
    kind: str  # "user" | "api_key"
    key: Key  # the credential it was found by
    user_id: int | None = None

    def revocation_keys(self) -> list[Key | tuple[str, int]]:
        """What revoking closes this principal's sockets by: its credential, and its user."""
        return [self.key] + ([("user_id", self.user_id)] if self.user_id is not None else [])


Key = tuple[str, str]  # ("session", session id) or ("key", sha256 of the key)


class Principals:
    def __init__(
        self,
        sessions: sessionmaker[Session],
        secret_key: str,
        ttl_s: float = 30.0,
        max_entries: int = 10_000,
    ) -> None:
        self.sessions = sessions
        self.secret_key = secret_key
        self.ttl_s = ttl_s
        self.max_entries = max_entries
        self._known: OrderedDict[Key, tuple[float, Principal]] = OrderedDict()
        self._forgotten = 0  # counts forgets: a lookup that began before one is not kept
        self._refreshing: dict[Key, asyncio.Task[None]] = {}

    async def resolve(
        self, credential: str | None, audience: str | None = None
    ) -> Principal | None:
        """The principal of a bearer credential, or None (missing, invalid, revoked).

        `audience` names a token made for one purpose only (the live view's cookie, "live");
        API keys are bearer credentials only."""
        if not credential:
            return None
        if credential.startswith(API_KEY_PREFIX):
            return await self.resolve_key(("key", sha256_hex(credential))) if not audience else None
        claims = read_token(self.secret_key, credential, audience=audience)
        if claims is None or not isinstance(claims.get("sid"), str):
            return None
        principal = await self.resolve_key(("session", claims["sid"]))
        if principal is None or principal.user_id != claims.get("uid"):
            return None
        return principal

    async def resolve_key(self, key: Key | None) -> Principal | None:
        """The principal of a credential's key (`Principal.key`), or None if it is gone."""
        if key is None:
            return None
        known = self._known.get(key)
        if known is not None:
            age = time.monotonic() - known[0]
            if age < self.ttl_s:
                if age > self.ttl_s / 2 and key not in self._refreshing:
                    self._refreshing[key] = asyncio.create_task(self._refresh(key))
                return known[1]
        return await self._look_up(key)

    async def _refresh(self, key: Key) -> None:
        try:
            await self._look_up(key)
        except Exception as exc:  # the database is away: the answer ages out as before
            log.warning("could not refresh a credential: %s", exc)

    async def _look_up(self, key: Key) -> Principal | None:
        """Read `key`'s principal from the database and remember the answer."""
        forgotten = self._forgotten
        try:
            principal = await run_in_threadpool(self._lookup, key)
        finally:
            self._refreshing.pop(key, None)
        if forgotten != self._forgotten:  # revoked meanwhile, maybe after this read
            self._known.pop(key, None)
        elif principal is not None:
            self._known[key] = (time.monotonic(), principal)
            self._known.move_to_end(key)
            while len(self._known) > self.max_entries:
                self._known.popitem(last=False)
        else:
            self._known.pop(key, None)
        return principal

    def forget_session(self, session_id: str) -> None:
        self._forgotten += 1
        self._known.pop(("session", session_id), None)

    def forget_user(self, user_id: int) -> None:
        """Forget every session of user `user_id` (deleted, or their password changed)."""
        self._forgotten += 1
        for key, (_, principal) in list(self._known.items()):
            if principal.user_id == user_id:
                self._known.pop(key, None)

    def forget_key(self, key_hash: str) -> None:
        self._forgotten += 1
        self._known.pop(("key", key_hash), None)

    def _lookup(self, key: Key) -> Principal | None:
        kind, value = key
        with self.sessions() as session:
            if kind == "key":
                row = session.scalar(select(ApiKeyRow).where(ApiKeyRow.key_hash == value))
                if row is None or row.revoked_at is not None:
                    return None
                return Principal(f"api-key:{row.name}", Role(row.role), "api_key", key)
            found = session.execute(
                select(SessionRow.expires_at, UserRow)
                .join(UserRow, UserRow.id == SessionRow.user_id)
                .where(SessionRow.id == value)
            ).first()
            if found is None or found[0] < datetime.now(UTC):
                return None
            user = found[1]
            return Principal(user.username, Role(user.role), "user", key, user.id)
