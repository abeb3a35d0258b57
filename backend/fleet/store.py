"""The fleet database writer: hard state written in order, in batched transactions, off the loop.

The hub changes fleet state in memory on its owner task and records each change here as
plain values (`insert`, `update`, `upsert`). One writer thread takes everything recorded so
far, writes it in one transaction (group commit: one statement per table, executemany) and
commits. `durable()` returns a future that resolves on the event loop once everything
recorded before the call is committed: whatever must follow hard state — an ack to a robot,
an assignment sent, a REST answer — waits for it, and the event loop never waits for the
database.

Updates of the same row within one batch are coalesced (the latest values win); rows are
written table by table in `TABLE_ORDER`, so a row is always inserted before it is updated
or referred to.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

from sqlalchemy import Connection, Engine, Table, bindparam, delete, insert, update
from sqlalchemy.exc import OperationalError

from backend.db.models import (
    AlertRow,
    ElevatorServiceRow,
    JobEventRow,
    JobRow,
    LeaseRow,
    MapVersionRow,
    RobotRow,
    WebhookDeliveryRow,
    WebhookRow,
)

log = logging.getLogger(__name__)

Row = dict[str, Any]

# Tables in the order a batch writes them (parents before children).
TABLE_ORDER: tuple[Table, ...] = tuple(
    model.__table__  # type: ignore[misc]
    for model in (
        RobotRow,
        MapVersionRow,
        JobRow,
        JobEventRow,
        AlertRow,
        LeaseRow,
        ElevatorServiceRow,
        WebhookRow,
        WebhookDeliveryRow,  # the webhook outbox: in the batch of the job change it reports
    )
)
_PRIMARY_KEY = {table.name: next(iter(table.primary_key.columns)).name for table in TABLE_ORDER}


@dataclass
class Batch:
    """What the owner recorded since the last commit, per table."""

    inserts: dict[str, list[Row]] = field(default_factory=dict)
    updates: dict[str, dict[Any, Row]] = field(default_factory=dict)
    puts: dict[str, dict[Any, Row | None]] = field(default_factory=dict)
    waiters: list[asyncio.Future[None]] = field(default_factory=list)

    def empty(self) -> bool:
        return not (self.inserts or self.updates or self.puts or self.waiters)

    def size(self) -> int:
        return (
            sum(len(rows) for rows in self.inserts.values())
            + sum(len(rows) for rows in self.updates.values())
            + sum(len(rows) for rows in self.puts.values())
        )


class StoreFailed(RuntimeError):
    """A batch could not be written; the changes it held are not durable."""


class Store:
    """Records hard-state changes on the loop; one thread writes them in batches."""

    def __init__(self, engine: Engine, retry_s: float = 0.5) -> None:
        self.engine = engine
        self.retry_s = retry_s
        self._batch = Batch()
        self._lock = threading.RLock()  # reentrant: `atomic()` holds it around records
        self._wake = threading.Event()
        self._stopping = False
        self._thread: threading.Thread | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self.committed_batches = 0
        self.last_error: str | None = None

    # ------------------------------------------------------------ on the loop

    def start(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._thread = threading.Thread(target=self._run, name="fleet-store", daemon=True)
        self._thread.start()

    async def stop(self) -> None:
        """Write what is recorded, then end the writer thread."""
        if self._thread is None:
            return
        with contextlib.suppress(StoreFailed):
            await self.durable()
        self._stopping = True
        self._wake.set()
        await asyncio.to_thread(self._thread.join, 10.0)
        self._thread = None

    @contextlib.contextmanager
    def atomic(self) -> Iterator[None]:
        """Everything recorded inside the block is committed in one transaction.

        The writer cannot take the batch meanwhile, so a change and what follows from it
        (a job event and its webhook outbox rows) are durable together or not at all. Keep
        the block short and free of waiting: the writer waits for it.
        """
        with self._lock:
            yield

    def insert(self, table: Table, row: Row) -> None:
        with self._lock:
            self._batch.inserts.setdefault(table.name, []).append(row)
        self._wake.set()

    def update(self, table: Table, row: Row) -> None:
        """Set the given columns of the row with this primary key (latest values win)."""
        key = row[_PRIMARY_KEY[table.name]]
        with self._lock:
            rows = self._batch.updates.setdefault(table.name, {})
            rows[key] = {**rows[key], **row} if key in rows else dict(row)
        self._wake.set()

    def put(self, table: Table, key: Any, row: Row | None) -> None:
        """The row with primary key `key` is now `row`, or absent (None); latest wins.

        For small tables whose rows come and go (leases); not mixed with insert/update.
        """
        with self._lock:
            self._batch.puts.setdefault(table.name, {})[key] = row
        self._wake.set()

    def durable(self) -> asyncio.Future[None]:
        """A future that resolves once everything recorded so far is committed."""
        assert self._loop is not None, "Store.start() first"
        future = self._loop.create_future()
        with self._lock:
            self._batch.waiters.append(future)
        self._wake.set()
        return future

    def then(self, effect: Callable[[], None]) -> None:
        """Run `effect` on the loop once everything recorded so far is committed."""

        def run(future: asyncio.Future[None]) -> None:
            if future.exception() is None:
                effect()

        self.durable().add_done_callback(run)

    def pending(self) -> int:
        """Rows recorded and not yet committed (back-pressure and /health use it)."""
        with self._lock:
            return self._batch.size()

    # ------------------------------------------------------------ the writer thread

    def _run(self) -> None:
        while True:
            self._wake.wait()
            with self._lock:
                batch, self._batch = self._batch, Batch()
                self._wake.clear()
            if batch.empty():
                if self._stopping:
                    return
                continue
            error = self._write(batch)
            self._resolve(batch.waiters, error)

    def _write(self, batch: Batch) -> Exception | None:
        """Write one batch, retrying while the database is unavailable."""
        delay = self.retry_s
        while True:
            try:
                # Core statements on a connection of its own: no ORM work per row.
                with self.engine.begin() as connection:
                    self._apply(connection, batch)
                self.committed_batches += 1
                self.last_error = None
                return None
            except OperationalError as exc:
                # Locked or unreachable: the fleet runs on in memory; try again.
                self.last_error = str(exc.orig)
                log.warning("database write failed (%s); retrying in %.1f s", exc.orig, delay)
                if self._stopping:
                    return exc
                time.sleep(delay)
                delay = min(delay * 2, 10.0)
            except Exception as exc:
                self.last_error = repr(exc)
                log.exception("database write failed; %d rows are not durable", batch.size())
                return exc

    @staticmethod
    def _apply(connection: Connection, batch: Batch) -> None:
        for table in TABLE_ORDER:
            name = table.name
            key = table.c[_PRIMARY_KEY[name]]
            rows = batch.inserts.get(name)
            if rows:
                connection.execute(insert(table), rows)
            for columns, group in _by_columns(batch.updates.get(name, {})).items():
                changed = [column for column in columns if column != key.name]
                if not changed:
                    continue
                statement = (
                    update(table)
                    .where(key == bindparam("k_"))
                    .values({column: bindparam(f"v_{column}") for column in changed})
                )
                params = [
                    {"k_": row[key.name], **{f"v_{column}": row[column] for column in changed}}
                    for row in group
                ]
                connection.execute(statement, params)
            puts = batch.puts.get(name)
            if puts:
                connection.execute(delete(table).where(key.in_(list(puts))))
                present = [row for row in puts.values() if row is not None]
                if present:
                    connection.execute(insert(table), present)

    def _resolve(self, waiters: list[asyncio.Future[None]], error: Exception | None) -> None:
        if not waiters or self._loop is None or self._loop.is_closed():
            return

        def resolve() -> None:
            for future in waiters:
                if future.done():
                    continue
                if error is None:
                    future.set_result(None)
                else:
                    future.set_exception(StoreFailed(f"not written: {error}"))

        with contextlib.suppress(RuntimeError):  # the loop closed meanwhile
            self._loop.call_soon_threadsafe(resolve)


def _by_columns(rows: dict[Any, Row]) -> dict[tuple[str, ...], list[Row]]:
    """Rows grouped by the set of columns they change (one executemany per group)."""
    groups: dict[tuple[str, ...], list[Row]] = {}
    for row in rows.values():
        groups.setdefault(tuple(sorted(row)), []).append(row)
    return groups
