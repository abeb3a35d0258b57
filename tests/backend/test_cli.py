"""The server's CLI commands, run through argparse as `labfleet` wires them."""

from __future__ import annotations

import argparse

import pytest
from sqlalchemy import select

from backend.cli import add_server_commands
from backend.db.models import ApiKeyRow, RobotRow, UserRow
from backend.db.session import make_engine, make_session_factory
from backend.security import sha256_hex, verify_password


@pytest.fixture
def run(tmp_path, monkeypatch):
    url = f"sqlite:///{tmp_path / 'cli.db'}"
    monkeypatch.setenv("LABFLEET_DATABASE_URL", url)
    monkeypatch.setenv("LABFLEET_DATA_DIR", str(tmp_path))
    parser = argparse.ArgumentParser(prog="labfleet")
    add_server_commands(parser.add_subparsers(dest="command"))

    def invoke(*argv: str) -> int:
        args = parser.parse_args(argv)
        return args.func(args)

    invoke.sessions = lambda: make_session_factory(make_engine(url))()  # type: ignore[attr-defined]
    return invoke


def test_user_create(run, capsys) -> None:
    assert run("user", "create", "bob", "--role", "operator", "--password", "harbour-lights-9") == 0
    with run.sessions() as session:
        user = session.scalar(select(UserRow).where(UserRow.username == "bob"))
        assert user.role == "operator" and verify_password(user.password_hash, "harbour-lights-9")
    assert run("user", "create", "bob", "--role", "operator") == 1


def test_api_key_create_prints_key_once_stores_hash(run, capsys) -> None:
    assert run("user", "api-key", "create", "lims") == 0
    key = capsys.readouterr().out.strip()
    assert key.startswith("lf_")
    with run.sessions() as session:
        assert session.scalar(select(ApiKeyRow.key_hash)) == sha256_hex(key)


def test_robot_token_creates_and_rotates(run, capsys) -> None:
    assert run("user", "robot-token", "1A", "--charger", "ch_2a") == 0
    first = capsys.readouterr().out.strip()
    assert run("user", "robot-token", "1A") == 0
    second = capsys.readouterr().out.strip()
    assert first != second
    with run.sessions() as session:
        robot = session.get(RobotRow, "1A")
        assert robot.token_hash == sha256_hex(second) and robot.charger == "ch_2a"


def test_serve_parser_options() -> None:
    parser = argparse.ArgumentParser()
    add_server_commands(parser.add_subparsers())
    args = parser.parse_args(["serve", "--port", "9000", "--no-live-view"])
    assert args.port == 9000 and args.no_live_view and callable(args.func)
