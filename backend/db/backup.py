"""Back up and restore the SQLite database with SQLite's online backup API.

`backup` copies a consistent snapshot while the server runs: one backup step under one read
transaction, which in WAL mode does not block the server's writers (they append to the WAL
meanwhile), so a busy server neither waits nor makes the copy start over. The copy is
checked (`PRAGMA integrity_check`), made self-contained (journal_mode=DELETE) and renamed
into place, so FILE is either a complete backup or absent.

`restore` writes a backup into the configured database through the same API (so a WAL
left beside the target is handled by SQLite) and then applies the migrations, so a backup
taken by an older version is brought up to date. Stop the server first: it keeps fleet
state in memory and would not see the restored rows.

PostgreSQL sites use pg_dump / pg_restore instead (docs/security.md).
"""

from __future__ import annotations

import os
import sqlite3
import time
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy.engine import make_url


class BackupError(RuntimeError):
    """The backup or restore cannot be done; the message says why."""


@dataclass(frozen=True)
class Summary:
    path: Path
    size_bytes: int
    jobs: int
    map_versions: int
    seconds: float


def sqlite_file(database_url: str) -> Path:
    """The file of a SQLite database URL; raises BackupError for any other database."""
    url = make_url(database_url)
    if url.get_backend_name() != "sqlite":
        raise BackupError(
            f"{url.get_backend_name()} database: labfleet db backup/restore is for SQLite; "
            "use pg_dump / pg_restore for PostgreSQL (docs/security.md)"
        )
    if not url.database or url.database == ":memory:":
        raise BackupError("an in-memory SQLite database cannot be backed up")
    return Path(url.database)


def _connect(path: Path) -> sqlite3.Connection:
    connection = sqlite3.connect(path, timeout=30, isolation_level=None)
    connection.execute("PRAGMA busy_timeout=30000")
    return connection


def _check(connection: sqlite3.Connection, what: str) -> tuple[int, int]:
    """Integrity-check a LabFleet database; its (jobs, map versions)."""
    (result,) = connection.execute("PRAGMA integrity_check").fetchone()
    if result != "ok":
        raise BackupError(f"{what} is damaged: {result}")
    tables = {row[0] for row in connection.execute("SELECT name FROM sqlite_master")}
    if not {"alembic_version", "jobs", "map_versions"} <= tables:
        raise BackupError(f"{what} is not a LabFleet database")
    (jobs,) = connection.execute("SELECT count(*) FROM jobs").fetchone()
    (versions,) = connection.execute("SELECT count(*) FROM map_versions").fetchone()
    return int(jobs), int(versions)


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def backup(database_url: str, target: Path) -> Summary:
    """Copy the database of `database_url` to `target` while the server may be running."""
    start = time.monotonic()
    source_path = sqlite_file(database_url)
    if not source_path.is_file():
        raise BackupError(f"no database at {source_path}")
    target = target.resolve()
    if target == source_path.resolve():
        raise BackupError("the backup file is the database itself")
    partial = target.with_name(target.name + ".partial")
    partial.unlink(missing_ok=True)
    # The copy holds every hash the database does: its owner's alone from the first byte.
    os.close(os.open(partial, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
    source, copy = _connect(source_path), _connect(partial)
    try:
        source.backup(copy)  # one step: one consistent snapshot, writers carry on (WAL)
        copy.execute("PRAGMA journal_mode=DELETE")
        jobs, versions = _check(copy, "the copy")
    except BaseException:
        copy.close()
        partial.unlink(missing_ok=True)
        raise
    finally:
        source.close()
    copy.close()
    _fsync(partial)
    partial.replace(target)
    _fsync(target.parent)
    return Summary(target, target.stat().st_size, jobs, versions, time.monotonic() - start)


def restore(backup_file: Path, database_url: str) -> Summary:
    """Replace the database of `database_url` with `backup_file`, then migrate it to head."""
    from backend.db.migrate import upgrade_head

    start = time.monotonic()
    target_path = sqlite_file(database_url)
    if not backup_file.is_file():
        raise BackupError(f"no backup at {backup_file}")
    source = _connect(backup_file)
    try:
        _check(source, str(backup_file))
        target_path.parent.mkdir(parents=True, exist_ok=True)
        target = _connect(target_path)
        try:
            source.backup(target)
            target.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        finally:
            target.close()
    finally:
        source.close()
    target_path.chmod(0o600)
    upgrade_head(database_url)
    check = _connect(target_path)
    try:
        jobs, versions = _check(check, "the restored database")
    finally:
        check.close()
    return Summary(
        target_path, target_path.stat().st_size, jobs, versions, time.monotonic() - start
    )
