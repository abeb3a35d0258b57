"""The `labfleet` command line: one entry point for every process of the system.

Each part registers its own commands; the server's commands are only there when the
server's dependencies are installed (a robot installs the agent alone).
"""

from __future__ import annotations

import argparse
import importlib
import sys

# (module, function) pairs that add subcommands; optional ones may be missing on a robot.
COMMAND_GROUPS = [
    ("backend.cli", "add_server_commands"),
    ("robot_agent.cli", "add_agent_commands"),
    ("robot_agent.sim.cli", "add_sim_commands"),
    ("robot_agent.vision.cli", "add_vision_commands"),
    ("maps.cli", "add_map_commands"),
    ("labfleet_cli.demo", "add_demo_command"),
    ("labfleet_sila.cli", "add_sila_command"),
]
# A missing module of these is a bug; any other missing module is an uninstalled extra.
OUR_PACKAGES = frozenset({"backend", "robot_agent", "maps", "labfleet_sila"})


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="labfleet", description="LabFleet: multifloor lab transport robots."
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module_name, function_name in COMMAND_GROUPS:
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name and exc.name.split(".")[0] in OUR_PACKAGES:
                raise
            continue  # that part's dependencies are not installed here
        getattr(module, function_name)(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
