"""Server commands of the `labfleet` CLI: `serve`, `openapi`, `user ...`, `db backup|restore`."""

from __future__ import annotations

import argparse
import sqlite3
import sys
from pathlib import Path
from typing import Any

from backend.data_dir import private_umask
from backend.settings import Settings
from backend.states import Role


def add_server_commands(subparsers: Any) -> None:
    """Register `serve` and `user {create,api-key,robot-token}` on `subparsers`."""
    serve = subparsers.add_parser("serve", help="run the RRC server (REST, websockets, live view)")
    serve.add_argument("--host", help="bind address (default LABFLEET_HOST or 127.0.0.1)")
    serve.add_argument("--port", type=int, help="port (default LABFLEET_PORT or 8000)")
    serve.add_argument("--live-view-port", type=int, help="viser port (0 = any free port)")
    serve.add_argument("--no-live-view", action="store_true", help="do not start the 3D view")
    serve.add_argument("--log-level", default="info")
    serve.set_defaults(func=cmd_serve)

    openapi = subparsers.add_parser(
        "openapi", help="print the REST API's OpenAPI document (docs/openapi.json is this)"
    )
    openapi.set_defaults(func=cmd_openapi)

    user = subparsers.add_parser("user", help="manage users, API keys and robot tokens")
    user_commands = user.add_subparsers(dest="user_command", metavar="ACTION", required=True)

    create = user_commands.add_parser("create", help="create a user")
    create.add_argument("username")
    create.add_argument("--role", choices=[r.value for r in Role], default=Role.viewer.value)
    create.add_argument("--password", help="default: generated and printed once")
    create.set_defaults(func=cmd_user_create)

    password = user_commands.add_parser(
        "password", help="set a user's password (ends the user's logins)"
    )
    password.add_argument("username")
    password.add_argument("--password", help="default: generated and printed once")
    password.set_defaults(func=cmd_user_password)

    api_key = user_commands.add_parser("api-key", help="API keys for LIMS clients")
    api_key_commands = api_key.add_subparsers(
        dest="api_key_command", metavar="ACTION", required=True
    )
    key_create = api_key_commands.add_parser("create", help="create a key (printed once)")
    key_create.add_argument("name")
    key_create.set_defaults(func=cmd_api_key_create)

    robot_token = user_commands.add_parser(
        "robot-token", help="create a robot or rotate its token (printed once)"
    )
    robot_token.add_argument("robot_id")
    robot_token.add_argument("--name", default="")
    robot_token.add_argument("--charger", help="station id of the robot's home charger")
    robot_token.set_defaults(func=cmd_robot_token)

    db = subparsers.add_parser("db", help="back up or restore the database (SQLite)")
    db_commands = db.add_subparsers(dest="db_command", metavar="ACTION", required=True)
    backup = db_commands.add_parser(
        "backup", help="copy the database to FILE (online: the server may be running)"
    )
    backup.add_argument("file", type=Path)
    backup.set_defaults(func=cmd_db_backup)
    restore = db_commands.add_parser(
        "restore", help="replace the database with backup FILE (stop the server first)"
    )
    restore.add_argument("file", type=Path)
    restore.set_defaults(func=cmd_db_restore)


def cmd_db_backup(args: argparse.Namespace) -> int:
    from backend.db.backup import BackupError, backup

    private_umask()
    settings = Settings()
    try:
        done = backup(settings.database_url, args.file)
    except (BackupError, sqlite3.Error, OSError) as exc:
        print(f"labfleet db backup: {exc}", file=sys.stderr)
        return 2
    print(
        f"backed up {settings.database_url} to {done.path} ({done.jobs} jobs, "
        f"{done.map_versions} map versions, {done.size_bytes // 1024} KiB) in {done.seconds:.2f} s"
    )
    return 0


def cmd_db_restore(args: argparse.Namespace) -> int:
    from backend.db.backup import BackupError, restore

    private_umask()
    settings = Settings()
    try:
        done = restore(args.file, settings.database_url)
    except (BackupError, sqlite3.Error, OSError) as exc:
        print(f"labfleet db restore: {exc}", file=sys.stderr)
        return 2
    print(
        f"restored {args.file} into {done.path} ({done.jobs} jobs, {done.map_versions} map "
        f"versions) in {done.seconds:.2f} s; start the server now"
    )
    return 0


def cmd_openapi(args: argparse.Namespace) -> int:
    import json

    from backend.main import create_app

    app = create_app(Settings(live_view_enabled=False, secret_key="openapi-document-only"))
    print(json.dumps(app.openapi(), indent=1, sort_keys=True))
    return 0


def cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn

    from backend.connections import guarded_protocol
    from backend.main import create_app

    overrides: dict[str, Any] = {}
    if args.host:
        overrides["host"] = args.host
    if args.port is not None:
        overrides["port"] = args.port
    if args.live_view_port is not None:
        overrides["live_view_port"] = args.live_view_port
    if args.no_live_view:
        overrides["live_view_enabled"] = False
    private_umask()  # the database, its journal and a generated key: 0600
    settings = Settings(**overrides)
    app = create_app(settings)
    app.state.own_process = True
    uvicorn.run(
        app,
        host=settings.host,
        port=settings.port,
        log_level=args.log_level,
        access_log=settings.access_log,
        ws_max_size=4 * 1024 * 1024,
        # An events frame is rendered once for every subscriber; compressed, it would be
        # compressed once per subscriber (hundreds of times). Put a compressing proxy in
        # front of slow links instead (docs/deployment.md).
        ws_per_message_deflate=False,
        timeout_keep_alive=settings.keep_alive_timeout_s,
        http=guarded_protocol(
            header_timeout_s=settings.header_timeout_s,
            max_per_address=settings.max_connections_per_address,
            max_connections=settings.max_connections,
            blocked=app.state.offenders.is_blocked,
            trusted=frozenset(settings.trusted_proxies),
            robot_gateways=lambda: app.state.robot_gateways,
        ),
        proxy_headers=True,
        forwarded_allow_ips=settings.trusted_proxies,
    )
    return 0


def _sessions(settings: Settings) -> Any:
    from backend.db.migrate import upgrade_head
    from backend.db.session import make_engine, make_session_factory

    private_umask()  # the CLI may create the database
    upgrade_head(settings.database_url)
    return make_session_factory(make_engine(settings.database_url, settings.sqlite_synchronous))


def _new_password(args: argparse.Namespace) -> str | None:
    """`--password` if it keeps the policy (else None, the rule on stderr), or a new one."""
    from backend.security import new_password, password_problem

    password = args.password or new_password()
    problem = password_problem(password, args.username)
    if problem is not None:
        print(f"refused: {problem}", file=sys.stderr)
        return None
    return password


def cmd_user_create(args: argparse.Namespace) -> int:
    from sqlalchemy.exc import IntegrityError

    from backend.accounts import create_user

    password = _new_password(args)
    if password is None:
        return 2
    try:
        with _sessions(Settings()).begin() as session:
            create_user(session, args.username, password, Role(args.role))
    except IntegrityError:
        print(f"user {args.username!r} already exists", file=sys.stderr)
        return 1
    print(f"created {args.role} {args.username!r}")
    if not args.password:
        print(f"password: {password}")
    return 0


def cmd_user_password(args: argparse.Namespace) -> int:
    from sqlalchemy import select

    from backend.accounts import end_sessions
    from backend.db.models import UserRow
    from backend.security import hash_password

    password = _new_password(args)
    if password is None:
        return 2
    with _sessions(Settings()).begin() as session:
        user = session.scalar(select(UserRow).where(UserRow.username == args.username))
        if user is None:
            print(f"no user {args.username!r}", file=sys.stderr)
            return 1
        user.password_hash = hash_password(password)
        ended = end_sessions(session, user.id)
    # A running server forgets cached logins within 30 s (backend.api.principals).
    print(f"password of {args.username!r} set; {len(ended)} login(s) ended")
    if not args.password:
        print(f"password: {password}")
    return 0


def cmd_api_key_create(args: argparse.Namespace) -> int:
    from backend.accounts import create_api_key

    with _sessions(Settings()).begin() as session:
        _, key = create_api_key(session, args.name)
    print(key)
    return 0


def cmd_robot_token(args: argparse.Namespace) -> int:
    from backend.accounts import upsert_robot_token
    from backend.security import new_robot_token

    token = new_robot_token(args.robot_id)
    with _sessions(Settings()).begin() as session:
        upsert_robot_token(session, args.robot_id, token, name=args.name, charger=args.charger)
    print(token)
    return 0
