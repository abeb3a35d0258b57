"""The fleet's database writer: batches, ordering, coalesced updates, retries, failures."""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import sqlite3
import threading
import time
from collections.abc import AsyncIterator
from datetime import UTC, datetime
from pathlib import Path

import pytest
from sqlalchemy import select

from backend.db.migrate import upgrade_head
from backend.db.models import JobEventRow, JobRow, LeaseRow, RobotRow
from backend.db.session import make_engine, make_session_factory
from backend.fleet.store import Store, StoreFailed

NOW = datetime(2026, 1, 1, tzinfo=UTC)


def job_row(job_id: int, **changes) -> dict:
    return {
        "id": job_id,
        "source": "a",
        "destination": "b",
        "floors": [2],
        "priority": 0,
        "note": "",
        "status": "queued",
        "created_by": "test",
        "created_at": NOW,
        "updated_at": NOW,
        "assign_acked": False,
        "cancel_requested": False,
        **changes,
    }


@pytest.fixture
def database(tmp_path: Path):
    url = f"sqlite:///{tmp_path / 'fleet.db'}"
    upgrade_head(url)
    engine = make_engine(url)
    return url, engine, make_session_factory(engine)


def run(coroutine):
    return asyncio.run(coroutine)


@contextlib.asynccontextmanager
async def running_store(url: str, retry_s: float = 0.5) -> AsyncIterator[Store]:
    """A started store on `url`, stopped (its writer ended) when the block ends."""
    store = Store(url, retry_s=retry_s)
    await store.start()
    try:
        yield store
    finally:
        await store.stop()


def test_rows_are_written_in_order_and_updates_coalesce(database) -> None:
    url, _, sessions = database

    async def scenario() -> None:
        async with running_store(url) as store:
            store.insert(
                RobotRow.__table__, {"id": "1A", "name": "1A", "token_hash": "h", "batteries": []}
            )
            store.insert(JobRow.__table__, job_row(1, robot_id="1A"))
            store.update(JobRow.__table__, {"id": 1, "status": "assigned"})
            store.update(JobRow.__table__, {"id": 1, "status": "running", "phase": "to_source"})
            store.insert(
                JobEventRow.__table__,
                {"job_id": 1, "seq": 1, "kind": "created", "detail": "", "ts": NOW},
            )
            await store.durable()

    run(scenario())
    with sessions() as session:
        job = session.get(JobRow, 1)
        assert (job.status, job.phase, job.robot_id) == ("running", "to_source", "1A")
        assert [e.kind for e in session.scalars(select(JobEventRow))] == ["created"]


def test_puts_replace_and_delete_rows(database) -> None:
    url, _, sessions = database
    lease = {"elevator_id": "E1", "holder": "1A", "job_id": None, "since": NOW, "occupants": []}

    async def scenario() -> None:
        async with running_store(url) as store:
            store.put(LeaseRow.__table__, "E1", lease)
            await store.durable()
            store.put(LeaseRow.__table__, "E1", None)
            store.put(LeaseRow.__table__, "E1", {**lease, "holder": "2B"})  # latest wins
            await store.durable()

    run(scenario())
    with sessions() as session:
        assert [row.holder for row in session.scalars(select(LeaseRow))] == ["2B"]


def test_a_locked_database_delays_the_write_and_loses_nothing(database) -> None:
    url, _, sessions = database
    blocker = sqlite3.connect(url.removeprefix("sqlite:///"), check_same_thread=False)

    async def scenario() -> float:
        async with running_store(url, retry_s=0.05) as store:
            blocker.execute("BEGIN EXCLUSIVE")
            threading.Timer(0.6, blocker.commit).start()  # another process holds the lock 0.6 s
            started = time.monotonic()
            store.insert(JobRow.__table__, job_row(1))
            await store.durable()
            waited = time.monotonic() - started
        return waited

    waited = run(scenario())
    assert waited >= 0.5  # it waited for the lock instead of losing the row
    with sessions() as session:
        assert session.get(JobRow, 1) is not None
    blocker.close()


def test_a_batch_that_cannot_be_written_fails_its_waiters(database) -> None:
    url, _, sessions = database

    async def scenario() -> None:
        async with running_store(url) as store:
            store.insert(JobRow.__table__, job_row(1))
            await store.durable()
            store.insert(JobRow.__table__, job_row(1))  # the same id again: a bug upstream
            with pytest.raises(StoreFailed):
                await store.durable()
            store.insert(JobRow.__table__, job_row(2))  # the writer goes on
            await store.durable()

    run(scenario())
    with sessions() as session:
        assert sorted(session.scalars(select(JobRow.id))) == [1, 2]


def test_a_killed_writer_process_is_started_again_and_the_next_batches_are_written(
    database,
) -> None:
    url, _, sessions = database

    async def scenario() -> None:
        async with running_store(url) as store:
            store.insert(JobRow.__table__, job_row(1))
            await store.durable()
            first = store.writer_pid
            assert first is not None
            os.kill(first, signal.SIGKILL)
            store.insert(JobRow.__table__, job_row(2))
            # Sent to a dead writer or to its successor: either failed (not known to be
            # written) or written, never left waiting.
            with contextlib.suppress(StoreFailed):
                await asyncio.wait_for(store.durable(), 10.0)
            store.insert(JobRow.__table__, job_row(3))
            await asyncio.wait_for(store.durable(), 10.0)
            assert store.writer_pid not in (None, first)

    run(scenario())
    with sessions() as session:
        assert {1, 3} <= set(session.scalars(select(JobRow.id)))


def test_effects_run_once_their_batch_is_committed_and_never_for_a_failed_one(database) -> None:
    url, _, sessions = database
    seen: list[tuple[str, bool]] = []

    def written(job_id: int) -> bool:
        with sessions() as session:
            return session.get(JobRow, job_id) is not None

    async def scenario() -> None:
        async with running_store(url) as store:
            store.insert(JobRow.__table__, job_row(1))
            store.then(lambda: seen.append(("first", written(1))))
            assert await store.durable("answer") == "answer"
            store.insert(JobRow.__table__, job_row(1))  # the same id again: this batch fails
            store.then(lambda: seen.append(("second", True)))
            with pytest.raises(StoreFailed):
                await store.durable()

    run(scenario())
    assert seen == [("first", True)]


def test_a_ctrl_c_to_the_process_group_does_not_end_the_writer(database) -> None:
    url, _, sessions = database

    async def scenario() -> None:
        async with running_store(url) as store:
            writer = store.writer_pid
            assert writer is not None
            os.kill(writer, signal.SIGINT)  # the server stops on its own, and ends the writer
            await asyncio.sleep(0.2)
            store.insert(JobRow.__table__, job_row(1))
            await asyncio.wait_for(store.durable(), 10.0)
            assert store.writer_pid == writer

    run(scenario())
    with sessions() as session:
        assert session.get(JobRow, 1) is not None
