"""How many times faster than real time the simulator runs with 5 robots all moving.

Starts `python -m robot_agent.sim` on the sample building with 5 robots, drives every robot
with its own RMC client concurrently (MOVE 1 m forth and back at 0.5 m/s, an SGM and a
POWER after each move, as an agent polls) for `--world-seconds`, and prints, per requested
`--speed`: world seconds driven per real second (the achieved time factor) and the
simulator process's CPU use. Aim: >= 20x.

    .venv/bin/python benchmarks/sim_speed.py [--speeds 20,50,100,200] [--world-seconds 120]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import subprocess
import sys
import time

from robot_agent.rmc import RmcClient

ROBOTS = ["1A", "2B", "3C", "4D", "5E"]
STEP_M, SPEED = 1.0, 0.5


def _cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of a process (Linux /proc)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


async def _drive(port: int, world_seconds: float) -> float:
    """Drive one robot until `world_seconds` of motion are done; returns world seconds driven."""
    client = RmcClient()
    await client.connect("127.0.0.1", port)
    driven, sign = 0.0, 1.0
    while driven < world_seconds:
        await client.move(sign * STEP_M, SPEED)
        driven += STEP_M / SPEED
        sign = -sign
        await client.stargazer_line()
        await client.power()
    await client.close()
    return driven


async def _run(speed: float, world_seconds: float) -> tuple[float, float]:
    process = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "robot_agent.sim",
            "--robots",
            ",".join(ROBOTS),
            "--speed",
            str(speed),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert process.stdout is not None
        info = json.loads(process.stdout.readline())
        cpu0, t0 = _cpu_seconds(process.pid), time.perf_counter()
        driven = await asyncio.gather(
            *(_drive(info["robots"][r]["port"], world_seconds) for r in ROBOTS)
        )
        real = time.perf_counter() - t0
        cpu = _cpu_seconds(process.pid) - cpu0
    finally:
        process.terminate()
        process.wait(timeout=10)
    return min(driven) / real, cpu / real


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speeds", default="20,50,100,200")
    parser.add_argument("--world-seconds", type=float, default=120.0)
    args = parser.parse_args()
    print(f"simulator speed, {len(ROBOTS)} robots moving, {args.world_seconds:.0f} world s each")
    print(f"{'requested':>10} {'achieved':>10} {'sim CPU':>8}")
    for speed in (float(s) for s in args.speeds.split(",")):
        achieved, cpu = asyncio.run(_run(speed, args.world_seconds))
        print(f"{speed:>9.0f}x {achieved:>9.1f}x {cpu:>7.0%}")


if __name__ == "__main__":
    main()
