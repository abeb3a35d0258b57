"""`labfleet agent`: run the robot agent (MFS) for one robot; `labfleet calibrate camera-arm`:
fit the camera-arm transform from recorded pairs into the robot's settings file."""

from __future__ import annotations

import argparse
import os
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
        "--stargazer",
        metavar="DEVICE",
        help="read the StarGazer from this serial port (e.g. /dev/ttyUSB0) instead of the RMC",
    )
    parser.add_argument(
        "--stargazer-baud",
        type=int,
        metavar="BAUD",
        help="the serial StarGazer's baud rate (default 9600, 8N1 as the sensor ships)",
    )
    parser.add_argument(
        "--settings",
        type=Path,
        help="the robot's settings file (NAME=value lines, e.g. written by `labfleet "
        "calibrate camera-arm`); the environment wins over it",
    )
    parser.add_argument(
        "--controller",
        action="append",
        default=[],
        metavar="ID=HOST:PORT",
        help="address of an elevator or door controller (overrides the map; repeatable)",
    )
    parser.set_defaults(func=_run)
    add_calibrate_commands(subparsers)


def add_calibrate_commands(subparsers: argparse._SubParsersAction) -> None:
    group = subparsers.add_parser("calibrate", help="calibrate the robot's sensors")
    commands = group.add_subparsers(dest="calibrate_command", metavar="WHAT", required=True)
    p = commands.add_parser(
        "camera-arm",
        help="fit the camera->arm transform from recorded pairs (paper 3.4.1 h)",
        description="Fit the rigid camera->arm transform (Kabsch) from pairs of the same "
        "point seen by the depth camera and touched by the arm; print each pair's residual "
        "and the RMS; refuse fewer than 4 pairs, pairs on one line or an RMS over "
        "--max-rms; write LABFLEET_VISION_CAMERA_TO_ARM into the settings file.",
    )
    p.add_argument("points", type=Path, help="CSV: cam_x,cam_y,cam_z,arm_x,arm_y,arm_z (metres)")
    p.add_argument(
        "--settings",
        type=Path,
        default=Path("robot.env"),
        help="the robot's settings file to write (default %(default)s)",
    )
    p.add_argument(
        "--max-rms",
        type=float,
        default=3.0,
        metavar="MM",
        help="refuse a fit whose RMS residual is above this, millimetres (default %(default)s)",
    )
    p.set_defaults(func=_calibrate_camera_arm)


def _calibrate_camera_arm(args: argparse.Namespace) -> int:
    from robot_agent.calibration import (
        CalibrationError,
        fit_camera_to_arm,
        read_pairs,
        write_settings,
    )

    try:
        camera, arm = read_pairs(args.points)
        fit = fit_camera_to_arm(camera, arm, max_rms_m=args.max_rms / 1000.0)
    except OSError as exc:
        print(f"labfleet calibrate: cannot read {args.points}: {exc}", file=sys.stderr)
        return 2
    except CalibrationError as exc:
        print(f"labfleet calibrate: refused: {exc}", file=sys.stderr)
        return 1
    for k, residual in enumerate(fit.residuals, start=1):
        print(f"pair {k}: residual {residual * 1000:.2f} mm")
    t = fit.transform[:3, 3]
    print(
        f"RMS {fit.rms_m * 1000:.2f} mm over {len(fit.residuals)} pairs; rotation "
        f"{fit.rotation_deg:.2f} deg, translation ({t[0]:.4f}, {t[1]:.4f}, {t[2]:.4f}) m"
    )
    write_settings(args.settings, fit.transform)
    print(f"wrote LABFLEET_VISION_CAMERA_TO_ARM to {args.settings}")
    return 0


def load_settings_file(path: Path) -> None:
    """Put the file's `NAME=value` lines into the environment, where not set already."""
    for line in path.read_text().splitlines():
        name, eq, value = line.strip().partition("=")
        if eq and name and not name.startswith("#"):
            os.environ.setdefault(name.strip(), value.strip())


def _run(args: argparse.Namespace) -> int:
    from robot_agent.agent import run_agent

    if args.settings:
        try:
            load_settings_file(args.settings)
        except OSError as exc:
            raise SystemExit(f"labfleet agent: cannot read {args.settings}: {exc}") from None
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
    if args.stargazer:
        overrides["stargazer_port"] = args.stargazer
    if args.stargazer_baud is not None:
        overrides["stargazer_baud"] = args.stargazer_baud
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
