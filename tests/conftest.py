"""Shared fixtures: a server app on a new, migrated database, SQLite and PostgreSQL.

Tests that use `database_url` (or `server_settings`/`client`, which use it) run once per
backend, with ids `[sqlite]` and `[postgresql]`; see tests/databases.py for how the
PostgreSQL server is found and when its variants are skipped.
"""

from __future__ import annotations

import functools
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.databases import BACKENDS, postgres_server, sqlite_url

REPO = Path(__file__).resolve().parents[1]
SAMPLE_MAP = REPO / "maps" / "buildings" / "celisca.yaml"
ADMIN_PASSWORD = "first-start-pass-1"  # keeps the password policy


@pytest.fixture(autouse=True, scope="session")
def _cheap_password_hashes() -> Iterator[None]:
    """argon2 at its production cost takes ~0.5 s a hash on a busy 2-core machine, and a
    test logs in and creates users several times; in-process servers of tests hash cheaply
    (hashes stay argon2id, verified from the parameters stored in them)."""
    from argon2 import PasswordHasher

    from backend import security

    patch = pytest.MonkeyPatch()
    patch.setattr(security, "_hasher", PasswordHasher(time_cost=1, memory_cost=1024, parallelism=1))
    yield
    patch.undo()


@pytest.fixture(autouse=True, scope="session")
def _test_clients_close_their_fake_robots() -> Iterator[None]:
    """A TestClient waits on exit for each websocket still open: a test that fails while
    a `FakeRobot` is connected would hang there (until pytest-timeout, its failure hidden).
    Each client closes the fake robots connected through it first."""
    from fastapi.testclient import TestClient

    exit_client = TestClient.__exit__

    def exit_closing_robots(self: TestClient, *exc: object) -> None:
        for robot in list(getattr(self, "fake_robots", ())):
            robot.close()
        exit_client(self, *exc)

    patch = pytest.MonkeyPatch()
    patch.setattr(TestClient, "__exit__", exit_closing_robots)
    yield
    patch.undo()


@pytest.fixture(autouse=True, scope="session")
def _first_start_map_read_once() -> Iterator[None]:
    """Reading the first-start map starts a limited worker interpreter (~0.8 s on this
    machine); the in-process servers of tests all start on the same sample file, so it is
    read once a session. Servers started as processes (tests/integration) read it as in
    production."""
    from backend import bootstrap

    read = functools.cache(bootstrap.load_map_file)
    patch = pytest.MonkeyPatch()
    patch.setattr(bootstrap, "load_map_file", lambda path, limits=None: read(path, limits))
    yield
    patch.undo()


@pytest.fixture(autouse=True, scope="session")
def _servers_in_tests_never_exit() -> Iterator[None]:
    """An in-process server whose failover lock looks lost (its short test interval
    missed under load) logs it instead of ending the test run with the process."""
    import logging

    from backend import failover

    patch = pytest.MonkeyPatch()
    patch.setattr(failover, "exit_process", logging.getLogger("tests").error)
    yield
    patch.undo()


@pytest.fixture(params=BACKENDS)
def database_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    """The URL of a new, empty database: a SQLite file, or a PostgreSQL database."""
    if request.param == "sqlite":
        yield sqlite_url(tmp_path)
        return
    server = postgres_server()
    url = server.create_database()
    try:
        yield url
    finally:
        server.drop_database(url)


@pytest.fixture
def server_settings(tmp_path: Path, database_url: str):
    """Settings for one test: new DB and temp data dir, no live view, fast ticks."""
    from backend.settings import Settings

    return Settings(
        environment="test",
        database_url=database_url,
        data_dir=tmp_path,
        secret_key="test-secret-key",
        admin_password=ADMIN_PASSWORD,
        map_file=SAMPLE_MAP,
        frontend_dir=tmp_path / "no-frontend",
        live_view_enabled=False,
        state_flush_interval_s=0.05,
        dispatch_interval_s=0.2,
        robot_disconnect_timeout_s=30.0,
        robot_heartbeat_timeout_s=60.0,  # the fake robots here send only what a test says
        min_battery_percent=20.0,
        # On PostgreSQL a server waits 3.5 lock checks after taking the lock (failover).
        failover_check_s=0.05,
    )


@pytest.fixture
def client(server_settings) -> Iterator:
    """A TestClient whose lifespan (migrations, bootstrap, hub) has run."""
    from fastapi.testclient import TestClient

    from backend.main import create_app

    with TestClient(create_app(server_settings)) as test_client:
        yield test_client
