"""The fleet database writer: hard state written in order, in batched transactions, off the loop.

The hub changes fleet state in memory on its owner task and records each change here as
plain values (`insert`, `update`, `put`). A writer process (backend/fleet/writer.py) takes
everything recorded so far, writes it in one transaction (group commit: one statement per
table, executemany) and commits; meanwhile the next batch gathers. `durable()` returns a
future that resolves on the event loop once everything recorded before the call is
committed: whatever must follow hard state — an ack to a robot, an assignment sent, a REST
answer — waits for it, and the event loop never waits for the database.

Updates of the same row within one batch are coalesced (the latest values win); rows are
written table by table in `TABLE_ORDER`, so a row is always inserted before it is updated
or referred to. Changes may be recorded from any thread; batches are sent from the loop.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import multiprocessing
import pickle
import socket
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from sqlalchemy import Table
from sqlalchemy.engine import make_url

from backend.fleet.writer import LENGTH, PRIMARY_KEY, Tables, frame
from backend.fleet.writer import main as writer_main

log = logging.getLogger(__name__)

Row = dict[str, Any]
T = TypeVar("T")
START_TIMEOUT_S = 30.0
RESTART_DELAY_S = 0.5
# Writers are forked from a server process that imported them once (a fresh interpreter,
# no threads): a writer starts in milliseconds, not the half second of its imports.
WRITERS = multiprocessing.get_context("forkserver")
WRITERS.set_forkserver_preload(["backend.fleet.writer"])


@dataclass
class Batch:
    """What the owner recorded since the last commit, per table."""

    inserts: dict[str, list[Row]] = field(default_factory=dict)
    updates: dict[str, dict[Any, Row]] = field(default_factory=dict)
    puts: dict[str, dict[Any, Row | None]] = field(default_factory=dict)
    waiters: list[tuple[asyncio.Future[Any], Any]] = field(default_factory=list)  # and value
    effects: list[Callable[[], None]] = field(default_factory=list)

    def empty(self) -> bool:
        return not (self.inserts or self.updates or self.puts or self.waiters or self.effects)

    def size(self) -> int:
        return (
            sum(len(rows) for rows in self.inserts.values())
            + sum(len(rows) for rows in self.updates.values())
            + sum(len(rows) for rows in self.puts.values())
        )

    def tables(self) -> Tables:
        return (self.inserts, self.updates, self.puts)


class StoreFailed(RuntimeError):
    """A batch could not be written; the changes it held are not durable."""


class Store:
    """Records hard-state changes; a writer process commits them in batches, one at a time."""

    def __init__(
        self, database_url: str, sqlite_synchronous: str = "FULL", retry_s: float = 0.5
    ) -> None:
        self.database_url = _absolute(database_url)
        self.sqlite_synchronous = sqlite_synchronous
        self.retry_s = retry_s
        self._batch = Batch()
        self._lock = threading.RLock()  # records may come from other threads (webhooks)
        self._depth = 0  # `atomic()` blocks open on the loop
        self._kick_scheduled = False
        self._in_flight: Batch | None = None  # sent to the writer, not yet answered
        self._loop: asyncio.AbstractEventLoop | None = None
        self._writer: asyncio.Transport | None = None
        self._ready: asyncio.Future[None] | None = None
        self._task: asyncio.Task[None] | None = None
        self._stopping = False
        self.committed_batches = 0
        self.last_error: str | None = None
        self.writer_pid: int | None = None

    # ------------------------------------------------------------ lifecycle

    async def start(self) -> None:
        """Start the writer process; returns once it is ready for batches."""
        self._loop = asyncio.get_running_loop()
        self._ready = self._loop.create_future()
        self._task = asyncio.create_task(self._run_forever(), name="fleet-store")
        try:
            async with asyncio.timeout(START_TIMEOUT_S):
                await asyncio.shield(self._ready)
        except BaseException:  # not started (or the start was cancelled): no writer left
            self._stopping = True
            self._task.cancel()
            raise

    async def stop(self) -> None:
        """Write what is recorded, then end the writer process."""
        if self._task is None:
            return
        with contextlib.suppress(StoreFailed):
            await self.durable()
        self._stopping = True
        if self._writer is not None:
            self._writer.close()  # the writer ends at the end of its input
        with contextlib.suppress(TimeoutError, asyncio.CancelledError):
            async with asyncio.timeout(10.0):
                await self._task
        self._task.cancel()
        self._task = None

    # ------------------------------------------------------------ recording

    @contextlib.contextmanager
    def atomic(self) -> Iterator[None]:
        """Everything recorded inside the block is committed in one transaction.

        No batch is sent meanwhile, so a change and what follows from it (a job event and
        its webhook outbox rows) are durable together or not at all; the batch goes to the
        writer as the outermost block ends. Use it on the loop, without waiting inside.
        """
        with self._lock:
            self._depth += 1
            try:
                yield
            finally:
                self._depth -= 1
        if not self._depth:
            self._send()

    def insert(self, table: Table, row: Row) -> None:
        with self._lock:
            self._batch.inserts.setdefault(table.name, []).append(row)
        self._recorded()

    def update(self, table: Table, row: Row) -> None:
        """Set the given columns of the row with this primary key (latest values win)."""
        key = row[PRIMARY_KEY[table.name]]
        with self._lock:
            rows = self._batch.updates.setdefault(table.name, {})
            rows[key] = {**rows[key], **row} if key in rows else dict(row)
        self._recorded()

    def put(self, table: Table, key: Any, row: Row | None) -> None:
        """The row with primary key `key` is now `row`, or absent (None); latest wins.

        For small tables whose rows come and go (leases); not mixed with insert/update.
        """
        with self._lock:
            self._batch.puts.setdefault(table.name, {})[key] = row
        self._recorded()

    def durable(self, value: T = None) -> asyncio.Future[T]:  # type: ignore[assignment]
        """A future of `value` that resolves once everything recorded so far is committed
        (or fails with `StoreFailed`)."""
        assert self._loop is not None, "Store.start() first"
        future: asyncio.Future[T] = self._loop.create_future()
        with self._lock:
            self._batch.waiters.append((future, value))
        self._recorded()
        return future

    def then(self, effect: Callable[[], None]) -> None:
        """Run `effect` on the loop once everything recorded so far is committed (as the
        writer's answer is read: a message to a robot leaves without another turn of the
        loop); never if it is not."""
        with self._lock:
            self._batch.effects.append(effect)
        self._recorded()

    def pending(self) -> int:
        """Rows recorded and not yet committed (back-pressure and /health use it)."""
        with self._lock:
            flying = self._in_flight.size() if self._in_flight else 0
            return self._batch.size() + flying

    # ------------------------------------------------------------ sending batches

    def _recorded(self) -> None:
        """Send the batch soon: after the current step of the loop (records made one after
        another share a batch) or as the `atomic()` block around them ends."""
        loop = self._loop
        with self._lock:
            if self._depth or self._kick_scheduled or loop is None:
                return
            self._kick_scheduled = True
        try:
            if _on_thread_of(loop):
                loop.call_soon(self._send)
            else:
                loop.call_soon_threadsafe(self._send)
        except RuntimeError:  # the loop closed meanwhile
            pass

    def _send(self) -> None:
        """Hand the batch to the writer unless one is being written (then it waits)."""
        with self._lock:
            self._kick_scheduled = False
            if self._depth or self._in_flight is not None or self._writer is None:
                return
            if self._batch.empty():
                return
            batch, self._batch = self._batch, Batch()
            self._in_flight = batch
        if not batch.size():  # only waiters: what they wait for is written already
            self._done(None)
            return
        self._writer.write(frame(batch.tables()))

    def _done(self, error: str | None) -> None:
        """The batch in flight is written (`error` None) or failed; send the next one."""
        with self._lock:
            batch, self._in_flight = self._in_flight, None
        if batch is not None:
            if error is None:
                if batch.size():
                    self.committed_batches += 1
                    self.last_error = None
            else:
                self.last_error = error
                log.error("database write failed; %d rows are not durable", batch.size())
            for future, value in batch.waiters:
                if future.done():
                    continue
                if error is None:
                    future.set_result(value)
                else:
                    future.set_exception(StoreFailed(f"not written: {error}"))
            for effect in batch.effects if error is None else ():
                try:
                    effect()
                except Exception:
                    log.exception("an effect of a committed batch failed")
        self._send()

    # ------------------------------------------------------------ the writer process

    async def _run_forever(self) -> None:
        while not self._stopping:
            try:
                await self._run_once()
            except Exception:
                log.exception("the database writer failed")
            self._writer = None
            if self._in_flight is not None:  # written or not: nobody can tell
                self._done("the database writer stopped")
            if not self._stopping:
                log.error("the database writer stopped; starting it again")
                await asyncio.sleep(RESTART_DELAY_S)

    async def _run_once(self) -> None:
        parent, child = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        process = WRITERS.Process(target=writer_main, args=(child,), name="fleet-writer")
        process.daemon = True  # ended with this process (and it ends at its socket's end)
        try:
            await asyncio.to_thread(process.start)  # the first one starts the fork server
        finally:
            child.close()
        self.writer_pid = process.pid
        try:
            loop = asyncio.get_running_loop()
            transport, link = await loop.create_unix_connection(
                lambda: _WriterLink(self, loop.create_future()), sock=parent
            )
            # The URL goes over the socket, not the command line (it may hold a password).
            transport.write(frame((self.database_url, self.sqlite_synchronous, self.retry_s)))
            await link.closed
        finally:
            if self._stopping:  # it ends once it has written what it was sent
                await asyncio.to_thread(process.join, 10.0)
            if process.exitcode is None:
                process.kill()
            await asyncio.to_thread(process.join)

    def _answer(self, kind: str, text: str | None, transport: asyncio.Transport) -> None:
        """What the writer said: ready, retrying (the database is away) or a batch's end."""
        if kind == "ready":
            self._writer = transport
            if self._ready is not None and not self._ready.done():
                self._ready.set_result(None)
            self._send()
        elif kind == "retrying":
            self.last_error = text
            log.warning("database write failed (%s); retrying", text)
        else:
            self._done(text if kind == "failed" else None)


class _WriterLink(asyncio.Protocol):
    """The store's end of the writer's socket: each answer is handled as it is read."""

    def __init__(self, store: Store, closed: asyncio.Future[None]) -> None:
        self.store = store
        self.closed = closed  # resolves when the writer's end is gone
        self.buffer = bytearray()
        self.transport: asyncio.Transport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def data_received(self, data: bytes) -> None:
        self.buffer += data
        while len(self.buffer) >= LENGTH.size:
            (size,) = LENGTH.unpack_from(self.buffer)
            end = LENGTH.size + size
            if len(self.buffer) < end:
                return
            kind, text = pickle.loads(self.buffer[LENGTH.size : end])
            del self.buffer[:end]
            assert self.transport is not None
            self.store._answer(kind, text, self.transport)

    def connection_lost(self, exc: Exception | None) -> None:
        if not self.closed.done():
            self.closed.set_result(None)


def _absolute(database_url: str) -> str:
    """The URL with a SQLite file's path made absolute here: the writer runs in the fork
    server's working directory, which need not be this process's now."""
    url = make_url(database_url)
    if url.get_backend_name() != "sqlite" or url.database in (None, "", ":memory:"):
        return database_url
    return url.set(database=str(Path(url.database).resolve())).render_as_string(hide_password=False)


def _on_thread_of(loop: asyncio.AbstractEventLoop) -> bool:
    try:
        return asyncio.get_running_loop() is loop
    except RuntimeError:
        return False
