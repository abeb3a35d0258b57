"""`labfleet db backup|restore`: SQLite's online backup, under writes, and back."""

from __future__ import annotations

import argparse
import sqlite3
import threading
from pathlib import Path

import pytest
from sqlalchemy import func, select

from backend.cli import add_server_commands
from backend.db.backup import BackupError, backup, restore
from backend.db.migrate import upgrade_head
from backend.db.models import JobRow
from backend.db.session import make_engine, make_session_factory


def database(path: Path) -> str:
    url = f"sqlite:///{path}"
    upgrade_head(url)
    return url


def add_jobs(url: str, count: int) -> None:
    sessions = make_session_factory(make_engine(url))
    for k in range(count):
        with sessions.begin() as session:
            session.add(JobRow(source="st_a", destination="st_b", note=f"job {k}"))


def job_count(url: str) -> int:
    with make_session_factory(make_engine(url))() as session:
        return int(session.scalar(select(func.count(JobRow.id))) or 0)


def test_backup_then_restore_into_an_empty_database(tmp_path: Path) -> None:
    url = database(tmp_path / "live.db")
    add_jobs(url, 25)
    done = backup(url, tmp_path / "copy.db")
    assert (done.jobs, done.path) == (25, (tmp_path / "copy.db").resolve())
    assert not (tmp_path / "copy.db.partial").exists()
    with sqlite3.connect(tmp_path / "copy.db") as copy:
        assert copy.execute("PRAGMA journal_mode").fetchone() == ("delete",)
    fresh = f"sqlite:///{tmp_path / 'fresh' / 'labfleet.db'}"
    assert restore(tmp_path / "copy.db", fresh).jobs == 25
    assert job_count(fresh) == 25


def test_restore_replaces_what_was_there(tmp_path: Path) -> None:
    url = database(tmp_path / "live.db")
    add_jobs(url, 3)
    backup(url, tmp_path / "three.db")
    add_jobs(url, 7)
    assert job_count(url) == 10
    restore(tmp_path / "three.db", url)
    assert job_count(url) == 3


def test_backup_while_jobs_are_written_is_a_consistent_snapshot(tmp_path: Path) -> None:
    url = database(tmp_path / "live.db")
    add_jobs(url, 50)
    stop = threading.Event()

    def write() -> None:
        sessions = make_session_factory(make_engine(url))
        while not stop.is_set():
            with sessions.begin() as session:
                session.add(JobRow(source="st_a", destination="st_b"))

    writer = threading.Thread(target=write)
    writer.start()
    try:
        done = backup(url, tmp_path / "copy.db")
    finally:
        stop.set()
        writer.join()
    assert 50 <= done.jobs <= job_count(url)


def test_not_a_labfleet_database_is_refused(tmp_path: Path) -> None:
    other = tmp_path / "other.db"
    sqlite3.connect(other).execute("CREATE TABLE t (x)").connection.commit()
    with pytest.raises(BackupError, match="not a LabFleet database"):
        restore(other, f"sqlite:///{tmp_path / 'x.db'}")


def test_postgresql_is_pointed_to_pg_dump(tmp_path: Path) -> None:
    with pytest.raises(BackupError, match="pg_dump"):
        backup("postgresql://rrc@db/labfleet", tmp_path / "x.db")


def test_cli_backup_and_restore(tmp_path: Path, monkeypatch, capsys) -> None:
    url = database(tmp_path / "live.db")
    add_jobs(url, 4)
    monkeypatch.setenv("LABFLEET_DATABASE_URL", url)
    parser = argparse.ArgumentParser(prog="labfleet")
    add_server_commands(parser.add_subparsers(dest="command"))

    def run(*argv: str) -> int:
        args = parser.parse_args(argv)
        return int(args.func(args))

    assert run("db", "backup", str(tmp_path / "b.db")) == 0
    assert "(4 jobs, 0 map versions" in capsys.readouterr().out
    monkeypatch.setenv("LABFLEET_DATABASE_URL", f"sqlite:///{tmp_path / 'new.db'}")
    assert run("db", "restore", str(tmp_path / "b.db")) == 0
    assert "(4 jobs" in capsys.readouterr().out
    assert run("db", "restore", str(tmp_path / "missing.db")) == 2
    assert "no backup at" in capsys.readouterr().err


def test_sqlite_synchronous_is_full_by_default(tmp_path: Path) -> None:
    engine = make_engine(f"sqlite:///{tmp_path / 's.db'}")
    with engine.connect() as connection:
        assert connection.exec_driver_sql("PRAGMA synchronous").scalar() == 2  # FULL
    engine = make_engine(f"sqlite:///{tmp_path / 's.db'}", "NORMAL")
    with engine.connect() as connection:
        assert connection.exec_driver_sql("PRAGMA synchronous").scalar() == 1
