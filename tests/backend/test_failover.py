"""Failover on PostgreSQL (backend/failover.py): one active server per database, never two.

Two real apps on one PostgreSQL database: the second is a standby while the first holds the
lock, and takes over when it lets go; an active whose lock connection is lost stops; SQLite
has no lock. (tests/integration/test_failover.py kills a server process mid-job.)
"""

from __future__ import annotations

import asyncio
import contextlib
import time

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, text
from sqlalchemy.pool import NullPool
from starlette.websockets import WebSocketDisconnect

from backend.failover import LOCK_KEY, STANDBY_DETAIL, Leadership
from backend.main import create_app
from tests.databases import sqlite_url
from tests.factories import eventually, login, post_job

ON_POSTGRESQL = pytest.mark.parametrize("database_url", ["postgresql"], indirect=True)


@ON_POSTGRESQL
def test_a_second_server_is_a_standby_until_the_active_lets_go(server_settings) -> None:
    settings = server_settings
    with contextlib.ExitStack() as standby_running:
        with TestClient(create_app(settings)) as active:
            headers = login(active)
            first_job = post_job(active, headers)
            standby = standby_running.enter_context(TestClient(create_app(settings)))
            health = standby.get("/api/v1/health")
            assert (health.status_code, health.json()["status"]) == (503, "standby")
            refused = standby.get("/api/v1/jobs", headers=headers)
            assert refused.status_code == 503
            assert refused.json() == {"detail": STANDBY_DETAIL}
            assert refused.headers["retry-after"] == "1"
            assert standby.post("/api/v1/auth/token", json={}).status_code == 503
            for path in ("/api/v1/events", "/api/v1/robots/ws"):
                with (
                    standby.websocket_connect(f"{path}?token=x") as ws,
                    pytest.raises(WebSocketDisconnect) as closed,
                ):
                    ws.receive_text()
                assert closed.value.code == 1013, path
            # The active works on meanwhile; the standby, having polled the lock several
            # times, stays one.
            second_job = post_job(active, headers)
            time.sleep(0.3)
            assert standby.get("/api/v1/health").status_code == 503

        # The active stopped and let the lock go: the standby takes over from the database.
        eventually(lambda: standby.get("/api/v1/health").status_code == 200, timeout=10)
        assert standby.get("/api/v1/health").json()["status"] == "ok"
        jobs = standby.get("/api/v1/jobs", headers=headers).json()
        assert [j["id"] for j in jobs] == [second_job, first_job]
        assert post_job(standby, headers) > second_job


def cut_the_lock_holder(database_url: str) -> None:
    """End the PostgreSQL session that holds the failover lock, as a lost connection does."""
    engine = create_engine(database_url, poolclass=NullPool)
    try:
        with engine.connect() as connection:
            ended = connection.scalar(
                text(
                    "SELECT pg_terminate_backend(pid) FROM pg_locks WHERE locktype = 'advisory' "
                    "AND granted AND objid = :key AND database = "
                    "(SELECT oid FROM pg_database WHERE datname = current_database())"
                ),
                {"key": LOCK_KEY},
            )
        assert ended, "nobody held the lock"
    finally:
        engine.dispose()


@ON_POSTGRESQL
def test_an_active_that_loses_its_lock_connection_stops_and_another_takes_over(
    database_url: str,
) -> None:
    async def run() -> None:
        started: list[tuple[str, int]] = []  # who started the fleet, after how many losses
        lost: list[str] = []

        async def start(name: str) -> None:
            started.append((name, len(lost)))

        first = Leadership(database_url, poll_s=0.05, check_s=0.1)
        second = Leadership(database_url, poll_s=0.05, check_s=0.1)
        first.lost = lost.append
        await first.start(lambda: start("first"))
        await second.start(lambda: start("second"))
        assert (first.active, second.active) == (True, False)
        await asyncio.sleep(0.5)
        assert started == [("first", 0)] and not lost  # never two actives

        await asyncio.to_thread(cut_the_lock_holder, database_url)
        async with asyncio.timeout(5):
            while not second.active:
                await asyncio.sleep(0.02)
        # The first had stopped acting (it would have exited) before the second started.
        assert started == [("first", 0), ("second", 1)]
        assert "lock" in lost[0]
        for leadership in (first, second):
            await leadership.stop()
            await leadership.release()

    asyncio.run(run())


def test_on_sqlite_there_is_no_lock_and_the_server_is_active(tmp_path) -> None:
    async def run() -> None:
        leadership = Leadership(sqlite_url(tmp_path), check_s=10.0)
        began = time.monotonic()
        await leadership.start(lambda: asyncio.sleep(0))
        assert leadership.active and time.monotonic() - began < 1.0  # no grace either
        await leadership.stop()

    asyncio.run(run())
