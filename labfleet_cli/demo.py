"""`labfleet demo`: the whole system on the embedded defaults, in one command.

SQLite in ./var, the sample building, three simulated robots with their agents, the server
on port 8000 and the live 3D view (with `--sila`, the SiLA 2 server on port 50052 too).
Stops everything on Ctrl-C, and on SIGTERM or SIGHUP (`kill`, a closed terminal, a service
manager): the processes it started run in sessions of their own, so without that they
would outlive it and hold its ports.
"""

from __future__ import annotations

import argparse
import secrets
import signal
import socket
import sys
import time
from pathlib import Path

from labfleet_cli.stack import Stack

DEMO_ROBOTS = ["1A", "2B", "3C"]
DEMO_BATTERIES = [95.0, 80.0, 65.0]
STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)  # beside Ctrl-C
DEMO_VEHICLE = "V1"  # --vda5050: one simulated VDA 5050 vehicle (docs/vda5050.md)


def add_demo_command(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("demo", help="run server, simulated robots and agents")
    parser.add_argument("--port", type=int, default=8000, help="web app and API port")
    parser.add_argument("--live-view-port", type=int, default=8080, help="live 3D view port")
    parser.add_argument(
        "--robots", type=int, default=3, choices=range(1, 4), help="simulated robots"
    )
    parser.add_argument("--speed", type=float, default=2.0, help="simulation time factor")
    parser.add_argument("--dir", type=Path, default=Path("var/demo"), help="data folder")
    parser.add_argument("--duration", type=float, default=0, help="stop after N s (0: never)")
    parser.add_argument(
        "--sila",
        action="store_true",
        help="also run the SiLA 2 server (TransportService; plain gRPC on 127.0.0.1)",
    )
    parser.add_argument("--sila-port", type=int, default=50052, help="SiLA 2 server port")
    parser.add_argument(
        "--vda5050",
        action="store_true",
        help="also run one simulated VDA 5050 vehicle (V1) through the server's master control",
    )
    parser.add_argument(
        "--vda5050-broker", default="mqtt://127.0.0.1:1883", help="MQTT broker for --vda5050"
    )
    parser.add_argument(
        "--vda5050-interface", default="uagv", help="VDA 5050 interface name (topic prefix)"
    )
    parser.set_defaults(func=_run)


def _admin_password(folder: Path) -> str:
    """The demo admin's password: made once, kept beside the demo database (not in git)."""
    path = folder / "admin-password.txt"
    if path.exists():
        return path.read_text().strip()
    folder.mkdir(parents=True, exist_ok=True)
    password = secrets.token_urlsafe(12)
    path.write_text(password + "\n")
    path.chmod(0o600)
    return password


def _stop(signum: int, frame: object) -> None:
    """A stop signal: once, as Ctrl-C; the Stack's context then stops every process it
    started (a second signal must not cut that short)."""
    for stop_signal in STOP_SIGNALS:
        signal.signal(stop_signal, signal.SIG_IGN)
    raise KeyboardInterrupt


def _run(args: argparse.Namespace) -> int:
    for stop_signal in STOP_SIGNALS:
        signal.signal(stop_signal, _stop)
    ports = (args.port, args.live_view_port, *((args.sila_port,) if args.sila else ()))
    busy = [p for p in ports if not _can_listen(p)]
    if busy:
        print(
            f"labfleet demo: port {busy[0]} is in use (another demo running?); "
            "stop it or pass --port / --live-view-port / --sila-port",
            file=sys.stderr,
        )
        return 2
    folder = args.dir.resolve()
    password = _admin_password(folder)
    robots = DEMO_ROBOTS[: args.robots]
    try:
        return _serve(args, folder, password, robots)
    except KeyboardInterrupt:
        print("stopped", flush=True)
        return 0
    except RuntimeError as exc:  # a process that did not start: its log says why
        print(f"labfleet demo: {exc}", file=sys.stderr)
        return 1
    except TimeoutError:
        print(f"labfleet demo: the robots did not connect; see {folder}/*.log", file=sys.stderr)
        return 1


def _start_sim(stack: Stack, args: argparse.Namespace, robots: list[str]) -> None:
    extra = []
    if args.vda5050:
        extra = [
            "--vda5050",
            DEMO_VEHICLE,
            "--vda5050-broker",
            args.vda5050_broker,
            "--vda5050-interface",
            args.vda5050_interface,
            "--vda5050-batteries",
            "75",
        ]
    stack.start_sim(robots, speed=args.speed, batteries=DEMO_BATTERIES[: len(robots)], extra=extra)


def _can_listen(port: int) -> bool:
    """Whether a server could listen on 127.0.0.1:`port` now (as servers do, past
    closed connections' TIME_WAIT)."""
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def _serve(args: argparse.Namespace, folder: Path, password: str, robots: list[str]) -> int:
    """Start everything, print where it is, and watch it until a process exits (1), the
    duration ends (0) or KeyboardInterrupt; every process is stopped on the way out."""
    with Stack(
        folder, port=args.port, live_view_port=args.live_view_port, admin_password=password
    ) as stack:
        print(f"starting LabFleet in {folder} ...", flush=True)
        vehicles = [DEMO_VEHICLE] if args.vda5050 else []
        if vehicles:  # the simulator first: the server's master control needs its controllers
            stack.env.update(
                {
                    "LABFLEET_VDA5050_BROKER_URL": args.vda5050_broker,
                    "LABFLEET_VDA5050_INTERFACE": args.vda5050_interface,
                }
            )
            _start_sim(stack, args, robots)
            stack.env.update(stack.controllers_env())
            stack.start_server()
            for serial in vehicles:
                stack.add_vda5050_vehicle(serial)
        else:
            stack.start_server()
            _start_sim(stack, args, robots)
        for robot_id in robots:
            stack.start_agent(robot_id)  # registers the robot (or rotates its token) first
        stack.wait_for(
            lambda: all(
                r["connected"] for r in stack.api("GET", "/robots") if r["id"] in robots + vehicles
            ),
            timeout=60,
        )
        sila = ""
        if args.sila:
            stack.start_sila(args.sila_port)
            sila = f"  SiLA 2:     127.0.0.1:{args.sila_port} (plain gRPC, this machine only)\n"
        print(
            f"\nLabFleet is running.\n"
            f"  web app:    {stack.base_url}/\n"
            f"  live view:  the web app's Live page (behind the login)\n"
            f"  API docs:   {stack.base_url}/docs\n"
            f"{sila}"
            f"  log in as:  admin / {password}\n"
            f"  robots:     {', '.join(robots + vehicles)} (simulated, time x{args.speed:g})\n"
            f"  logs:       {folder}/*.log\n"
            f"Press Ctrl-C to stop.",
            flush=True,
        )
        deadline = time.monotonic() + args.duration if args.duration else None
        while deadline is None or time.monotonic() < deadline:
            for name, proc in list(stack.processes.items()):
                if proc.poll() is not None:
                    print(f"{name} exited with {proc.returncode}; see {folder}/{name}.log")
                    return 1
            time.sleep(1)
    return 0
