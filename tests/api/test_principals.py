"""A known credential is answered from memory; past half its life it is read again in the
background (a busy client never waits for the database), and a credential forgotten while
that read runs stays forgotten."""

from __future__ import annotations

import asyncio
import time

from backend.api.principals import Key, Principal, Principals
from backend.states import Role

KEY: Key = ("key", "hash-of-a-key")


class CountingPrincipals(Principals):
    """Principals whose database answers after `delay_s` and counts its lookups."""

    def __init__(self, ttl_s: float, delay_s: float = 0.0) -> None:
        super().__init__(sessions=None, secret_key="s", ttl_s=ttl_s)  # type: ignore[arg-type]
        self.lookups = 0
        self.delay_s = delay_s
        self.revoked = False

    def _lookup(self, key: Key) -> Principal | None:
        self.lookups += 1
        read = None if self.revoked else Principal("api-key:lims", Role.operator, "api_key", key)
        time.sleep(self.delay_s)  # the row was read; the answer takes this long to come back
        return read


def test_an_aging_answer_is_refreshed_in_the_background_without_waiting() -> None:
    async def scenario() -> None:
        principals = CountingPrincipals(ttl_s=0.4, delay_s=0.2)
        assert await principals.resolve_key(KEY) is not None
        assert principals.lookups == 1
        assert await principals.resolve_key(KEY) is not None  # young: from memory
        assert principals.lookups == 1
        await asyncio.sleep(0.25)  # past half of its 0.4 s
        started = time.monotonic()
        assert await principals.resolve_key(KEY) is not None
        assert time.monotonic() - started < 0.1  # answered at once, not after the 0.2 s read
        await asyncio.sleep(0.3)  # the background read ends (0.2 s) ...
        assert principals.lookups == 2
        started = time.monotonic()
        assert await principals.resolve_key(KEY) is not None  # ... and renewed the answer:
        assert time.monotonic() - started < 0.1  # 0.55 s after the first read, still known

    asyncio.run(scenario())


def test_a_key_forgotten_during_a_background_read_stays_forgotten() -> None:
    async def scenario() -> None:
        principals = CountingPrincipals(ttl_s=0.4, delay_s=0.2)
        await principals.resolve_key(KEY)
        await asyncio.sleep(0.25)
        await principals.resolve_key(KEY)  # starts the background read
        await asyncio.sleep(0.05)
        principals.revoked = True  # revoked in the database after the read began ...
        principals.forget_key(KEY[1])  # ... and the route says so
        await asyncio.sleep(0.3)
        principals.revoked = False  # not what decides: the key must be read again
        lookups = principals.lookups
        await principals.resolve_key(KEY)
        assert principals.lookups == lookups + 1

    asyncio.run(scenario())


def test_an_expired_answer_is_read_again_before_answering() -> None:
    async def scenario() -> None:
        principals = CountingPrincipals(ttl_s=0.1)
        await principals.resolve_key(KEY)
        await asyncio.sleep(0.15)
        principals.revoked = True
        assert await principals.resolve_key(KEY) is None
        assert principals.lookups == 2

    asyncio.run(scenario())
