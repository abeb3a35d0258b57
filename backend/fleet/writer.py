"""The fleet database writer process: writes the store's batches, one transaction each.

`Store` (backend/fleet/store.py) runs `main` in a child process (forked from a server that
imported this module once) and talks to it over a socket pair. The writer has a GIL of its
own: a commit no longer waits for the event loop's thread to give up the interpreter after
every SQLite call, which under 1,000 robots' telemetry made a four-row commit take ten
times its 0.24 ms (docs/performance.md).

Frames are a 4-byte length and a pickle. The parent sends `(database_url,
sqlite_synchronous, retry_s)` first, then one `Tables` per batch; the writer answers each
batch with `("retrying", error)` while the database is locked or unreachable (the rows are
kept and written once it is back) and then `("done", None)` or `("failed", error)`.
"""

from __future__ import annotations

import pickle
import signal
import socket
import struct
import time
from typing import Any

from sqlalchemy import Connection, Table, bindparam, delete, insert, update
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
from backend.db.session import make_engine

Row = dict[str, Any]
# One batch as plain values: inserts (table -> rows), updates and puts (table -> key -> row).
Tables = tuple[dict[str, list[Row]], dict[str, dict[Any, Row]], dict[str, dict[Any, Row | None]]]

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
PRIMARY_KEY = {table.name: next(iter(table.primary_key.columns)).name for table in TABLE_ORDER}

LENGTH = struct.Struct("!I")  # the frame head: the pickle's length


def frame(value: object) -> bytes:
    """`value` as one frame of the writer's protocol."""
    body = pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)
    return LENGTH.pack(len(body)) + body


def apply(connection: Connection, tables: Tables) -> None:
    """Write one batch on `connection`, table by table in `TABLE_ORDER`.

    Core statements, one executemany per table and set of changed columns: no ORM work
    per row.
    """
    inserts, updates, puts = tables
    for table in TABLE_ORDER:
        name = table.name
        key = table.c[PRIMARY_KEY[name]]
        rows = inserts.get(name)
        if rows:
            connection.execute(insert(table), rows)
        for columns, group in _by_columns(updates.get(name, {})).items():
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
        put = puts.get(name)
        if put:
            connection.execute(delete(table).where(key.in_(list(put))))
            present = [row for row in put.values() if row is not None]
            if present:
                connection.execute(insert(table), present)


def _by_columns(rows: dict[Any, Row]) -> dict[tuple[str, ...], list[Row]]:
    """Rows grouped by the set of columns they change (one executemany per group)."""
    groups: dict[tuple[str, ...], list[Row]] = {}
    for row in rows.values():
        groups.setdefault(tuple(sorted(row)), []).append(row)
    return groups


def _read(channel: socket.socket) -> Any:
    """The next frame's value; None once the parent has closed its end."""
    head = _read_exactly(channel, LENGTH.size)
    if head is None:
        return None
    body = _read_exactly(channel, LENGTH.unpack(head)[0])
    return None if body is None else pickle.loads(body)


def _read_exactly(channel: socket.socket, size: int) -> bytes | None:
    chunks, left = [], size
    while left:
        chunk = channel.recv(min(left, 1 << 20))
        if not chunk:
            return None
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


def main(channel: socket.socket) -> None:
    """Write the batches that arrive on `channel` until the parent closes it."""
    # A Ctrl-C reaches the whole process group: the server stops, and it ends this writer
    # (by closing its end) once what it recorded is written.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    config = _read(channel)
    if config is None:
        return
    database_url, sqlite_synchronous, retry_s = config
    engine = make_engine(database_url, sqlite_synchronous, 1, 0)
    channel.sendall(frame(("ready", None)))
    while (tables := _read(channel)) is not None:
        delay = retry_s
        while True:
            try:
                with engine.begin() as connection:
                    apply(connection, tables)
                reply: tuple[str, str | None] = ("done", None)
                break
            except OperationalError as exc:
                # Locked or unreachable: the fleet runs on in memory; try again.
                channel.sendall(frame(("retrying", str(exc.orig))))
                time.sleep(delay)
                delay = min(delay * 2, 10.0)
            except Exception as exc:
                reply = ("failed", repr(exc))
                break
        channel.sendall(frame(reply))
    engine.dispose()
