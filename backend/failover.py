"""Failover on PostgreSQL: of the servers on one database, the holder of a lock is active.

Each server asks for a session-level advisory lock (`pg_try_advisory_lock`) on a connection
of its own, kept for the server's lifetime. The one that gets it is **active**: it
migrates, bootstraps and runs the fleet, as a single server does. The others are
**standbys**: they answer `/api/v1/health` with 503 `"status": "standby"` (so a load
balancer routes to the active), every other request with 503 and `Retry-After`, close
websockets with 1013 (try again later), and ask for the lock again every
`failover_poll_s`. When the active dies, PostgreSQL ends its session and frees the lock; a
standby takes it and starts the fleet from the database, exactly as a fresh start does.

Fencing, so that two servers never act at once: the active confirms every
`failover_check_s` that its session still holds the lock, and exits at once (status 3, for
a supervisor to restart it as a standby) when a confirmation fails or takes longer than
`CONFIRM_CHECKS` intervals. So a former active stops at most 1 + `CONFIRM_CHECKS` intervals
after its session ended; a server that has taken the lock waits `GRACE_CHECKS` intervals,
a little longer, before it writes anything.

On SQLite there is one server: no lock, always active.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
from collections.abc import Awaitable, Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any, TypeVar

from sqlalchemy.engine import make_url

from backend.middleware import ASGIApp, Receive, Scope, Send, send_json

log = logging.getLogger(__name__)
T = TypeVar("T")

LOCK_KEY = 0x4C46_0001  # the one lock every LabFleet server of a database asks for
# pg_locks shows a bigint advisory key as classid (high 32 bits), objid (low), objsubid 1.
_HOLDS_LOCK = (
    "SELECT count(*) FROM pg_locks WHERE locktype = 'advisory' AND granted"
    f" AND pid = pg_backend_pid() AND classid = 0 AND objid = {LOCK_KEY} AND objsubid = 1"
)
CONFIRM_CHECKS = 2.0  # a confirmation slower than this many intervals: the lock is lost
GRACE_CHECKS = 1 + CONFIRM_CHECKS + 0.5  # after taking the lock (see above)
EXIT_LOST = 3  # the exit status of an active that lost the lock
HEALTH_PATH = "/api/v1/health"  # the one route a standby serves (its route says standby)
STANDBY_DETAIL = "standby: the active server is elsewhere"
CLOSE_TRY_AGAIN_LATER = 1013


def exit_process(reason: str) -> None:
    """Stop this process at once: no cleanup, which would write to the database."""
    log.critical("%s: this server must no longer act; exiting (status %d)", reason, EXIT_LOST)
    logging.shutdown()
    os._exit(EXIT_LOST)


class Leadership:
    """Whether this server is the active one, and the lock that decides it.

    `active` is true once the fleet runs here (the `StandbyGate` lets requests through).
    `lost` is called when an active server can no longer confirm its lock, and when a
    standby that took the lock fails to start the fleet; it must stop the process
    (`exit_process`; tests put a recorder in).
    """

    def __init__(self, database_url: str, poll_s: float = 1.0, check_s: float = 1.0) -> None:
        url = make_url(database_url)
        self.contended = url.get_backend_name() == "postgresql"
        self._conninfo = url.set(drivername="postgresql").render_as_string(hide_password=False)
        self.poll_s = poll_s
        self.check_s = check_s
        self.active = False
        self.lost: Callable[[str], None] = exit_process
        self._connection: Any = None  # psycopg.Connection holding the lock (or asking)
        # The connection's one thread: never queued behind other work of the process
        # (a confirmation must not time out waiting for a worker).
        self._thread: ThreadPoolExecutor | None = None
        self._tasks: list[asyncio.Task[None]] = []  # taking over, confirming the lock

    # ------------------------------------------------------------ on the loop

    async def start(self, start_fleet: Callable[[], Awaitable[None]]) -> None:
        """Become active now (`start_fleet` has run on return) if the lock is free or there
        is none; else return at once as a standby, which runs `start_fleet` in the
        background once it takes the lock."""
        if await self._take():
            self._fence()
            await start_fleet()
            self.active = True
        else:
            log.warning("standby: another server holds this database's lock; waiting for it")
            self._tasks.append(asyncio.create_task(self._take_over(start_fleet), name="standby"))

    async def stop(self) -> None:
        """Stop waiting for the lock or confirming it (the fleet stops next, then `release`)."""
        self.active = False
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await task
        self._tasks = []

    async def release(self) -> None:
        """Free the lock (and its connection): another server may take over."""
        if self._thread is not None:
            await self._on_lock_thread(self._close)
            self._thread.shutdown(wait=False)
            self._thread = None

    async def _take_over(self, start_fleet: Callable[[], Awaitable[None]]) -> None:
        while not await self._take():
            await asyncio.sleep(self.poll_s)
        log.warning("took the database's lock: starting the fleet as the active server")
        self._fence()
        try:
            await start_fleet()
        except Exception:
            log.exception("the fleet did not start")
            self.lost("the fleet did not start after taking the lock")
            return
        self.active = True
        log.warning("active: this server runs the fleet now")

    def _fence(self) -> None:
        """Confirm the lock from now on, while the fleet starts and runs."""
        if self.contended:
            self._tasks.append(asyncio.create_task(self._confirm_forever(), name="fence"))

    async def _take(self) -> bool:
        """Ask for the lock once; taken, wait out the grace. Always true on SQLite."""
        if not self.contended:
            return True
        try:
            taken = await self._on_lock_thread(self._try_lock)
        except Exception as exc:  # the database is unreachable: a standby asks again later
            log.warning("cannot ask the database for the lock: %s", exc)
            await self._on_lock_thread(self._close)
            return False
        if taken:
            await asyncio.sleep(GRACE_CHECKS * self.check_s)
        return taken

    async def _confirm_forever(self) -> None:
        while True:
            await asyncio.sleep(self.check_s)
            timeout = CONFIRM_CHECKS * self.check_s
            try:
                async with asyncio.timeout(timeout):
                    held = await self._on_lock_thread(self._holds_lock)
            except TimeoutError:
                self.lost(f"the lock was not confirmed within {timeout:g} s")
                return
            except Exception as exc:
                self.lost(f"the lock's connection failed ({exc})")
                return
            if not held:
                self.lost("the lock is no longer held")
                return

    async def _on_lock_thread(self, work: Callable[[], T]) -> T:
        if self._thread is None:
            self._thread = ThreadPoolExecutor(1, thread_name_prefix="failover-lock")
        return await asyncio.get_running_loop().run_in_executor(self._thread, work)

    # ------------------------------------------------------------ on the lock's thread

    def _try_lock(self) -> bool:
        import psycopg

        if self._connection is None:
            self._connection = psycopg.connect(
                self._conninfo,
                autocommit=True,  # never idle in a transaction, which may be timed out
                connect_timeout=5,
                application_name="labfleet failover lock",
                keepalives=1,
                keepalives_idle=5,
                keepalives_interval=1,
                keepalives_count=3,
            )
        row = self._connection.execute("SELECT pg_try_advisory_lock(%s)", (LOCK_KEY,))
        return bool(row.fetchone()[0])

    def _holds_lock(self) -> bool:
        if self._connection is None:
            return False
        # A psycopg connection never reconnects by itself: the answer comes from the
        # session that took the lock.
        return bool(self._connection.execute(_HOLDS_LOCK).fetchone()[0])

    def _close(self) -> None:
        connection, self._connection = self._connection, None
        if connection is not None:
            with contextlib.suppress(Exception):
                connection.close()


class StandbyGate:
    """Until the fleet runs here, requests get 503 (health answers itself) and websockets
    are closed with 1013 (try again later), so clients go to the active server."""

    def __init__(self, app: ASGIApp, *, leadership: Leadership) -> None:
        self.app = app
        self.leadership = leadership

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if self.leadership.active or scope["type"] == "lifespan":
            await self.app(scope, receive, send)
        elif scope["type"] == "http":
            if scope["path"] == HEALTH_PATH:
                await self.app(scope, receive, send)
            else:
                await send_json(send, 503, STANDBY_DETAIL, headers=[(b"retry-after", b"1")])
        elif scope["type"] == "websocket":
            await receive()  # websocket.connect
            # Accepted, then closed: a browser sees the close code, not a failed handshake.
            await send({"type": "websocket.accept"})
            await send(
                {"type": "websocket.close", "code": CLOSE_TRY_AGAIN_LATER, "reason": "standby"}
            )
