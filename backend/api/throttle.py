"""Login throttling: failed logins per account and per address, and hashing concurrency.

A password check (argon2) costs tens of milliseconds of CPU by design. Without limits a
few clients guessing passwords in parallel starve the server, and nothing stops guessing.
`LoginThrottle` counts failures per account and per client address within a window and
refuses further attempts (429 with `Retry-After`) for a lockout that doubles with every
further failure; a success clears the account's count. At most `concurrent` checks run at
once, and at most `waiting` more wait for their turn; beyond that logins get 429 at once.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TypeVar

from starlette.concurrency import run_in_threadpool

T = TypeVar("T")
K = TypeVar("K")


@dataclass
class Failures:
    """The recent failures of one account or address, and how often it was locked out."""

    times: list[float] = field(default_factory=list)
    locked_until: float = 0.0
    lockouts: int = 0

    def add(self, now: float, window_s: float) -> int:
        """Count a failure at `now`; how many there are within the last `window_s`."""
        self.times = [t for t in self.times if now - t < window_s] + [now]
        return len(self.times)

    def lock(self, now: float, base_s: float, max_s: float) -> None:
        """Locked out from `now` for `base_s`, doubled for every earlier lockout (at most
        `max_s`)."""
        self.locked_until = now + min(base_s * 2**self.lockouts, max_s)
        self.lockouts += 1


def forget_old(failures: dict[K, Failures], now: float, window_s: float) -> dict[K, Failures]:
    """`failures` without the entries neither locked nor failing lately, once it holds
    10,000 (a flood of one-off addresses must not grow it for ever)."""
    if len(failures) < 10_000:
        return failures
    return {
        key: f
        for key, f in failures.items()
        if f.locked_until > now or (f.times and now - f.times[-1] < window_s)
    }


class TooManyLogins(Exception):
    """Refused before checking the password; retry after `retry_after` seconds."""

    def __init__(self, retry_after: float, why: str) -> None:
        super().__init__(why)
        self.retry_after = max(1, round(retry_after))
        self.why = why


class LoginThrottle:
    def __init__(
        self,
        per_account: int = 5,
        per_address: int = 20,
        window_s: float = 300.0,
        lockout_s: float = 30.0,
        max_lockout_s: float = 900.0,
        concurrent: int = 2,
        waiting: int = 16,
        clock: Callable[[], float] = time.monotonic,
        offenders: Offenders | None = None,
    ) -> None:
        self.offenders = offenders
        self.limits = {"account": per_account, "address": per_address}
        self.window_s = window_s
        self.lockout_s = lockout_s
        self.max_lockout_s = max_lockout_s
        self.clock = clock
        self._failures: dict[tuple[str, str], Failures] = {}
        self._checks = asyncio.Semaphore(concurrent)
        self._waiting_limit = waiting
        self._waiting = 0

    def check(self, username: str, address: str) -> None:
        """Raise `TooManyLogins` when the account or the address is locked out."""
        now = self.clock()
        for kind, key in (("account", username), ("address", address)):
            failures = self._failures.get((kind, key))
            if failures is not None and failures.locked_until > now:
                raise TooManyLogins(
                    failures.locked_until - now, f"too many failed logins for this {kind}"
                )

    def failed(self, username: str, address: str) -> None:
        if self.offenders is not None:
            self.offenders.failed(address)
        now = self.clock()
        for kind, key in (("account", username), ("address", address)):
            failures = self._failures.setdefault((kind, key), Failures())
            if failures.add(now, self.window_s) >= self.limits[kind]:
                failures.lock(now, self.lockout_s, self.max_lockout_s)
        self._failures = forget_old(self._failures, now, self.window_s)

    def succeeded(self, username: str) -> None:
        self._failures.pop(("account", username), None)

    async def run_check(self, check: Callable[[], T]) -> T:
        """Run a password check on a worker thread, a few at a time (429 when too many)."""
        if self._waiting >= self._waiting_limit:
            raise TooManyLogins(1, "too many logins at once; try again in a moment")
        self._waiting += 1
        try:
            async with self._checks:
                return await run_in_threadpool(check)
        finally:
            self._waiting -= 1


class Offenders:
    """Addresses that keep failing to authenticate are refused at the door for a while.

    Each failed credential (a robot token, an events credential, a password) counts against
    the client's address; `limit` failures within `window_s` block it for `block_s`, doubled
    each time it is blocked again (at most `max_block_s`); `limit` 0 blocks no one. A
    blocked address's new connections are closed before any HTTP is parsed
    (backend.connections), so a flood of bad credentials costs the server almost nothing
    and the fleet keeps its time. A `trusted` proxy is never blocked at the door: it speaks
    for many clients, whose failures count against their forwarded addresses.
    """

    def __init__(
        self,
        limit: int = 50,
        window_s: float = 60.0,
        block_s: float = 30.0,
        max_block_s: float = 600.0,
        trusted: frozenset[str] = frozenset(),
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.limit = limit
        self.trusted = trusted
        self.window_s = window_s
        self.block_s = block_s
        self.max_block_s = max_block_s
        self.clock = clock
        self._failures: dict[str, Failures] = {}

    def failed(self, address: str | None) -> None:
        if not address:
            return
        now = self.clock()
        failures = self._failures.setdefault(address, Failures())
        if self.limit and failures.add(now, self.window_s) >= self.limit:
            failures.lock(now, self.block_s, self.max_block_s)
            failures.times = []  # the next block needs `limit` new failures
        self._failures = forget_old(self._failures, now, self.window_s)

    def is_blocked(self, address: str | None) -> bool:
        """Whether connections from `address` are refused now (a dictionary lookup)."""
        failures = self._failures.get(address or "")
        if failures is None or address in self.trusted:
            return False
        return failures.locked_until > self.clock()
