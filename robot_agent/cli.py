"""`labfleet agent`: run the robot agent (MFS) for one robot."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pydantic import ValidationError

from robot_agent.settings import AgentSettings, read_token


def add_agent_commands(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("agent", help="run the robot agent for one robot")
    parser.add_argument("--robot-id", help="robot id, e.g. 1A")
    parser.add_argument(
        "--server",
        action="append",
        default=[],
        metavar="URL",
        help="RRC robot websocket URL; with failover every server's (repeatable or "
        "comma-separated, tried in turn)",
    )
    parser.add_argument(
        "--token-file",
        type=Path,
        help="file holding this robot's token (or LABFLEET_AGENT_TOKEN / _TOKEN_FILE)",
    )
    # Kept for old scripts; `ps` shows command lines to every user of the machine.
    parser.add_argument("--token", help=argparse.SUPPRESS)
    parser.add_argument("--rmc", help="host:port of the robot's RMC (or the simulator)")
    parser.add_argument("--charger", help="home charger station id")
    parser.add_argument(
        "--controller",
        action="append",
        default=[],
        metavar="ID=HOST:PORT",
        help="address of an elevator or door controller (overrides the map; repeatable)",
    )
    parser.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from robot_agent.agent import run_agent

    overrides: dict[str, object] = {}
    if args.robot_id:
        overrides["robot_id"] = args.robot_id
    if args.server:
        overrides["server_url"] = ",".join(args.server)
    if args.token:
        print(
            "labfleet agent: --token is visible to every user in `ps`; "
            "use --token-file or LABFLEET_AGENT_TOKEN",
            file=sys.stderr,
        )
        overrides["token"] = args.token
    if args.token_file:
        overrides["token_file"] = args.token_file
    if args.charger:
        overrides["charger"] = args.charger
    if args.rmc:
        host, _, port = args.rmc.rpartition(":")
        if not host or not port.isdigit():
            raise SystemExit(f"--rmc must be host:port, got {args.rmc!r}")
        overrides["rmc_host"], overrides["rmc_port"] = host, int(port)
    if args.controller:
        pairs = [c.partition("=") for c in args.controller]
        bad = [
            c for c, (_, eq, addr) in zip(args.controller, pairs, strict=True) if not eq or not addr
        ]
        if bad:
            raise SystemExit(f"--controller must be ID=host:port, got {bad[0]!r}")
        overrides["controllers"] = {k: v for k, _, v in pairs}
    try:
        settings = AgentSettings(**overrides)
    except ValidationError as exc:
        problems = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())
        raise SystemExit(f"labfleet agent: {problems}") from None
    try:
        settings = settings.model_copy(update={"token": read_token(settings)})
    except ValueError as exc:
        raise SystemExit(f"labfleet agent: {exc}") from None
    run_agent(settings)
    return 0
