"""`labfleet sim`: run the whole simulated world (robots, elevators, doors) in one process.

Prints one JSON line when every server listens, e.g.
`{"robots": {"1A": {"port": 40001, "charger": "ch_2a", "start": "ch_2a", "floor": 2}},
"elevators": {"E1": {"port": 40004, "offline": false}}, "doors": {"D1": {"mode": "auto",
"port": null}}}`, then runs until SIGTERM or SIGINT and exits 0.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import signal
import sys

from robot_agent.sim.settings import SimSettings
from robot_agent.sim.world import RobotSpec, World


def _csv(text: str) -> list[str]:
    return [part.strip() for part in text.split(",") if part.strip()]


def add_sim_commands(subparsers: argparse._SubParsersAction) -> None:
    """Register the `sim` command (its `func` takes the parsed Namespace, returns the exit code)."""
    p = subparsers.add_parser("sim", help="run simulated robots, elevators and doors")
    p.add_argument("--map", default=None, help="building YAML (default: the sample building)")
    p.add_argument("--robots", default="1A", help="robot ids, comma-separated")
    p.add_argument("--chargers", default="", help="home charger station per robot, comma-separated")
    p.add_argument("--batteries", default="", help="initial battery %% per robot, comma-separated")
    p.add_argument("--speed", type=float, default=10.0, help="time factor (world s per real s)")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port-base", type=int, default=0, help="0: free ports; else consecutive")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--fail-press", type=float, default=0.0, help="rate of button presses that miss")
    p.add_argument("--fail-arm", type=float, default=0.0, help="rate of GRASP/PLACE failures")
    p.add_argument("--door-stuck", type=float, default=0.0, help="rate of elevator doors sticking")
    p.add_argument("--controller-offline", action="store_true", help="AECs answer ERR offline")
    p.add_argument("--garbage-rate", type=float, default=0.0, help="share of garbage SGM lines")
    p.add_argument("--misread-rate", type=float, default=0.0, help="share of SGM lines, wrong ID")
    p.add_argument("--multi-id", action="store_true", help="StarGazer multi-ID firmware")
    p.add_argument("--view-radius", type=float, default=1.25, help="StarGazer view radius, m")
    p.add_argument("--dock-tolerance", type=float, default=0.05, help="m from the charger node")
    p.add_argument("--battery-scale", type=float, default=1.0, help="multiplies drain rates")
    p.set_defaults(func=run_sim)


def specs_from_args(args: argparse.Namespace) -> list[RobotSpec]:
    """Robot specs from --robots, --chargers and --batteries (ValueError naming the problem)."""
    ids = _csv(args.robots)
    if not ids:
        raise ValueError("--robots: give at least one robot id")
    chargers = _csv(args.chargers)
    batteries = [float(b) for b in _csv(args.batteries)]
    if len(chargers) > len(ids) or len(batteries) > len(ids):
        raise ValueError("--chargers/--batteries: more values than robots")
    if any(not 0 <= b <= 100 for b in batteries):
        raise ValueError("--batteries: percentages must be 0..100")
    return [
        RobotSpec(
            robot_id,
            charger=chargers[i] if i < len(chargers) else None,
            battery=batteries[i] if i < len(batteries) else 100.0,
        )
        for i, robot_id in enumerate(ids)
    ]


def settings_from_args(args: argparse.Namespace) -> SimSettings:
    return SimSettings(
        speed=args.speed,
        seed=args.seed,
        fail_press=args.fail_press,
        fail_arm=args.fail_arm,
        door_stuck=args.door_stuck,
        controller_offline=args.controller_offline,
        garbage_rate=args.garbage_rate,
        misread_rate=args.misread_rate,
        multi_id=args.multi_id,
        view_radius=args.view_radius,
        dock_tolerance=args.dock_tolerance,
        battery_scale=args.battery_scale,
    )


def run_sim(args: argparse.Namespace) -> int:
    """Run the world until SIGTERM/SIGINT; 0 on a clean stop, 2 on bad options or map."""
    from maps.io import default_building_path, load_building

    try:
        building = load_building(args.map or default_building_path())
        world = World(building, specs_from_args(args), settings_from_args(args))
    except (ValueError, OSError) as exc:
        print(f"labfleet sim: {exc}", file=sys.stderr)
        return 2
    return asyncio.run(_serve(world, args.host, args.port_base))


async def _serve(world: World, host: str, port_base: int) -> int:
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        with contextlib.suppress(NotImplementedError):
            loop.add_signal_handler(sig, stop.set)
    try:
        info = await world.start(host, port_base)
    except OSError as exc:
        print(f"labfleet sim: cannot listen: {exc}", file=sys.stderr)
        await world.close()
        return 2
    print(json.dumps(info), flush=True)
    await stop.wait()
    await world.close()
    return 0


def main(argv: list[str] | None = None) -> int:
    """`python -m robot_agent.sim ...`: the `sim` command without the rest of the CLI."""
    parser = argparse.ArgumentParser(prog="labfleet")
    add_sim_commands(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["sim", *(sys.argv[1:] if argv is None else argv)])
    return args.func(args)
