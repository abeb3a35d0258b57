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
from urllib.parse import urlsplit

from robot_agent.sim.settings import SimSettings
from robot_agent.sim.vda5050 import SimVehicle, VehicleSpec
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
    v = p.add_argument_group("VDA 5050 vehicles (issue 22; need the server extra's aiomqtt)")
    v.add_argument(
        "--vda5050", default="", help="serial numbers of VDA 5050 vehicles, comma-separated"
    )
    v.add_argument("--vda5050-broker", default="mqtt://127.0.0.1:1883", help="MQTT broker URL")
    v.add_argument("--vda5050-interface", default="uagv", help="interface name (topic prefix)")
    v.add_argument("--vda5050-manufacturer", default="SimVendor")
    v.add_argument("--vda5050-chargers", default="", help="home charger per vehicle")
    v.add_argument("--vda5050-batteries", default="", help="initial battery %% per vehicle")
    v.add_argument(
        "--vda5050-state-interval", type=float, default=1.0, help="real s between states"
    )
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


def vehicles_from_args(args: argparse.Namespace) -> list[VehicleSpec]:
    """VDA 5050 vehicle specs from --vda5050 and its options (ValueError naming the problem)."""
    serials = _csv(args.vda5050)
    chargers = _csv(args.vda5050_chargers)
    batteries = [float(b) for b in _csv(args.vda5050_batteries)]
    if len(chargers) > len(serials) or len(batteries) > len(serials):
        raise ValueError("--vda5050-chargers/--vda5050-batteries: more values than vehicles")
    if any(not 0 <= b <= 100 for b in batteries):
        raise ValueError("--vda5050-batteries: percentages must be 0..100")
    return [
        VehicleSpec(
            serial,
            manufacturer=args.vda5050_manufacturer,
            charger=chargers[i] if i < len(chargers) else None,
            battery=batteries[i] if i < len(batteries) else 100.0,
        )
        for i, serial in enumerate(serials)
    ]


def broker_address(url: str) -> tuple[str, int]:
    """(host, port) of an `mqtt://host:port` URL (ValueError naming the problem)."""
    parsed = urlsplit(url)
    if parsed.scheme not in ("mqtt", "tcp") or not parsed.hostname:
        raise ValueError(f"broker URL {url!r}: expected mqtt://host[:port]")
    return parsed.hostname, parsed.port or 1883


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
        vehicles = vehicles_from_args(args)
        broker = broker_address(args.vda5050_broker)
        robots = specs_from_args(args)
        robots += [RobotSpec(v.serial, charger=v.charger, battery=v.battery) for v in vehicles]
        world = World(building, robots, settings_from_args(args))
    except (ValueError, OSError) as exc:
        print(f"labfleet sim: {exc}", file=sys.stderr)
        return 2
    fleet = [
        SimVehicle(
            world,
            world.robots[v.serial],
            v,
            args.vda5050_interface,
            broker,
            args.vda5050_state_interval,
        )
        for v in vehicles
    ]
    return asyncio.run(_serve(world, args.host, args.port_base, fleet))


async def _serve(
    world: World, host: str, port_base: int, vehicles: list[SimVehicle] | None = None
) -> int:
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
    vda5050: dict[str, dict[str, object]] = {}
    for vehicle in vehicles or []:
        server = await vehicle.serve_control(host, 0)
        robot = info["robots"].pop(vehicle.spec.serial)
        vda5050[vehicle.spec.serial] = {
            **robot,
            "control_port": server.sockets[0].getsockname()[1],
            "manufacturer": vehicle.spec.manufacturer,
            "interface": vehicle.interface,
        }
        vehicle.start()
    info["vda5050"] = vda5050
    print(json.dumps(info), flush=True)
    await stop.wait()
    for vehicle in vehicles or []:
        await vehicle.close()
    await world.close()
    return 0


def main(argv: list[str] | None = None) -> int:
    """`python -m robot_agent.sim ...`: the `sim` command without the rest of the CLI."""
    parser = argparse.ArgumentParser(prog="labfleet")
    add_sim_commands(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["sim", *(sys.argv[1:] if argv is None else argv)])
    return args.func(args)
