"""The databases tests run on: SQLite always, PostgreSQL too when it is reachable.

`LABFLEET_TEST_POSTGRES_URL` names a database on the test server (the role must have
CREATEDB); every test gets a new, empty database there, created from `template0` and
dropped afterwards. Without a reachable server the PostgreSQL variants are skipped, unless
`LABFLEET_REQUIRE_POSTGRES=1` (set by CI), which makes that a failure.
"""

from __future__ import annotations

import os
import uuid
from functools import cache
from pathlib import Path

import pytest

DEFAULT_POSTGRES_URL = "postgresql+psycopg://labfleet@127.0.0.1:5432/labfleet_test"
BACKENDS = ["sqlite", "postgresql"]
TEST_DB_PREFIX = "labfleet_t_"


def postgres_url() -> str:
    return os.environ.get("LABFLEET_TEST_POSTGRES_URL") or DEFAULT_POSTGRES_URL


def postgres_required() -> bool:
    return os.environ.get("LABFLEET_REQUIRE_POSTGRES", "") not in ("", "0")


class PostgresServer:
    """The test server: creates and drops one database per test."""

    def __init__(self, url: str) -> None:
        from sqlalchemy import create_engine
        from sqlalchemy.engine import make_url
        from sqlalchemy.pool import NullPool

        self.url = make_url(url)
        self._admin = create_engine(
            self.url,
            isolation_level="AUTOCOMMIT",  # CREATE/DROP DATABASE refuse a transaction
            poolclass=NullPool,
            connect_args={"connect_timeout": 3},
        )

    def check(self) -> None:
        from sqlalchemy import text

        with self._admin.connect() as connection:
            connection.execute(text("SELECT 1"))

    def create_database(self) -> str:
        from sqlalchemy import text

        name = TEST_DB_PREFIX + uuid.uuid4().hex[:16]
        with self._admin.connect() as connection:
            connection.execute(text(f'CREATE DATABASE "{name}" TEMPLATE template0'))
            # Commits need not wait for the WAL flush (the server itself is not crashed in
            # tests); saves ~4 ms a commit on this machine's disk, visibility is unchanged.
            connection.execute(text(f'ALTER DATABASE "{name}" SET synchronous_commit = off'))
        return self.url.set(database=name).render_as_string(hide_password=False)

    def drop_database(self, url: str) -> None:
        from sqlalchemy import text
        from sqlalchemy.engine import make_url

        name = make_url(url).database
        assert name and name.startswith(TEST_DB_PREFIX), name
        with self._admin.connect() as connection:
            # FORCE: a test that failed may leave a server process or pool connected.
            connection.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))


@cache
def _connect() -> PostgresServer | str:
    """The server, or why it cannot be used (checked once per session)."""
    url = postgres_url()
    try:
        import psycopg  # noqa: F401
    except ImportError:
        return "psycopg is not installed (pip install '.[postgres]', or make install)"
    from sqlalchemy.exc import SQLAlchemyError

    try:
        server = PostgresServer(url)
        server.check()
    except SQLAlchemyError as exc:
        first_line = str(getattr(exc, "orig", exc) or exc).strip().splitlines()[0]
        return f"PostgreSQL is not reachable at {url}: {first_line}"
    return server


def postgres_server() -> PostgresServer:
    """The test server; skips (fails with LABFLEET_REQUIRE_POSTGRES=1) when unusable."""
    server = _connect()
    if isinstance(server, PostgresServer):
        return server
    hint = "set LABFLEET_TEST_POSTGRES_URL, or LABFLEET_REQUIRE_POSTGRES=1 to fail instead"
    if postgres_required():
        pytest.fail(f"{server} (LABFLEET_REQUIRE_POSTGRES is set)", pytrace=False)
    pytest.skip(f"{server}; {hint}")


def sqlite_url(folder: Path) -> str:
    return f"sqlite:///{folder / 'labfleet.db'}"
