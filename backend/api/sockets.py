"""Open websockets by the credentials they stand for: revoking a credential closes them.

A browser's events stream or live view stays open for hours; checking its credential only
at the handshake would let a deleted user, a revoked API key or a logged-out session keep
watching the fleet. Each such socket is `watch`ed under the keys of its principal
(`Principal.revocation_keys`); `revoke(key)` wakes every socket under that key, and
`serve_until_revoked` then closes it with 4401, the code a bad credential gets at the door.
Robot sockets are closed by the hub when a robot's token is rotated (same code).
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Coroutine, Hashable, Iterable, Iterator
from typing import Any

from fastapi import WebSocket

from backend.gateway.rules import CLOSE_UNAUTHORIZED

__all__ = ["CLOSE_UNAUTHORIZED", "OpenSockets", "serve_until_revoked"]


class OpenSockets:
    """Revocation events of open websockets, by credential key; lives on the event loop."""

    def __init__(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._by_key: dict[Hashable, set[asyncio.Event]] = {}

    @contextlib.contextmanager
    def watch(self, keys: Iterable[Hashable]) -> Iterator[asyncio.Event]:
        """An event set when any of `keys` is revoked while the `with` block runs."""
        revoked = asyncio.Event()
        keys = list(keys)
        for key in keys:
            self._by_key.setdefault(key, set()).add(revoked)
        try:
            yield revoked
        finally:
            for key in keys:
                watching = self._by_key.get(key)
                if watching is not None:
                    watching.discard(revoked)
                    if not watching:
                        del self._by_key[key]

    def revoke(self, key: Hashable) -> None:
        """Close every socket watched under `key` (callable from any thread)."""
        try:
            on_loop = asyncio.get_running_loop() is self._loop
        except RuntimeError:
            on_loop = False
        if on_loop:
            self._revoke(key)
        else:  # sync routes run on worker threads; events belong to the loop
            self._loop.call_soon_threadsafe(self._revoke, key)

    def _revoke(self, key: Hashable) -> None:
        for revoked in self._by_key.get(key, ()):
            revoked.set()

    def count(self, key: Hashable) -> int:
        """How many open sockets are watched under `key` (for tests and metrics)."""
        return len(self._by_key.get(key, ()))


async def serve_until_revoked(
    websocket: WebSocket, revoked: asyncio.Event, serve: Coroutine[Any, Any, None]
) -> None:
    """Run `serve` (the socket's whole conversation) until it ends or `revoked` is set;
    on revocation the socket is closed with 4401."""
    work = asyncio.ensure_future(serve)
    waiter = asyncio.ensure_future(revoked.wait())
    try:
        await asyncio.wait([work, waiter], return_when=asyncio.FIRST_COMPLETED)
    finally:
        for task in (work, waiter):
            task.cancel()
        for task in (work, waiter):
            with contextlib.suppress(BaseException):
                await task
    if revoked.is_set():
        with contextlib.suppress(Exception):
            await websocket.close(CLOSE_UNAUTHORIZED, "credential revoked")
