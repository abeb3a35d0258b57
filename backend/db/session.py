"""Engine and session factory; SQLite gets WAL, a busy timeout and foreign keys.

SQLite runs `synchronous=FULL` by default: in WAL mode, NORMAL does not sync the WAL at
each commit, so a power loss can drop the last acknowledged transactions (a job the API
answered 201 for, a job event a robot got its `ack` for). FULL syncs every commit; the
cost is measured by `benchmarks/db_sync.py` (docs/security.md).

Other databases (PostgreSQL) get a connection pool of `pool_size` connections plus up to
`max_overflow` more under load, each checked before use (a server restart or a firewall
that dropped an idle connection then costs a reconnect, not a failed request).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker

SYNCHRONOUS = ("FULL", "NORMAL", "EXTRA", "OFF")


def _sqlite_pragmas(synchronous: str) -> Callable[[Any, Any], None]:
    def on_connect(dbapi_connection: Any, _record: Any) -> None:
        cursor = dbapi_connection.cursor()
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute("PRAGMA busy_timeout=5000")
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.execute(f"PRAGMA synchronous={synchronous}")
        cursor.close()

    return on_connect


def make_engine(
    database_url: str,
    sqlite_synchronous: str = "FULL",
    pool_size: int = 5,
    max_overflow: int = 10,
) -> Engine:
    """An engine for `database_url`; creates the folder of a SQLite file if needed.

    `sqlite_synchronous` is SQLite's `PRAGMA synchronous` (FULL, NORMAL, EXTRA or OFF).
    `pool_size` connections are kept, `max_overflow` more may open under load; a checkout
    waits at most 10 s, so a starved pool is an error, never a hang.
    """
    if sqlite_synchronous.upper() not in SYNCHRONOUS:
        raise ValueError(f"sqlite_synchronous must be one of {', '.join(SYNCHRONOUS)}")
    url = make_url(database_url)
    kwargs: dict[str, Any] = {}
    in_memory = url.get_backend_name() == "sqlite" and url.database in (None, "", ":memory:")
    if not in_memory:
        kwargs.update(pool_size=pool_size, max_overflow=max_overflow, pool_timeout=10)
    if url.get_backend_name() == "sqlite":
        if not in_memory:
            Path(url.database).parent.mkdir(parents=True, exist_ok=True)
        kwargs["connect_args"] = {"check_same_thread": False, "timeout": 5}
    else:
        kwargs["pool_pre_ping"] = True
    engine = create_engine(url, **kwargs)
    if url.get_backend_name() == "sqlite":
        event.listen(engine, "connect", _sqlite_pragmas(sqlite_synchronous.upper()))
    return engine


def make_session_factory(engine: Engine) -> sessionmaker[Session]:
    return sessionmaker(engine, expire_on_commit=False)
