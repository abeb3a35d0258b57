"""The serial StarGazer reader's cost: CPU and write-to-line latency through a real pty.

A pseudo-terminal stands in for the USB-serial adapter; this script writes a multi-ID
reading into its master at `--rates` lines a second (the sensor sends about 10) for
`--seconds` each, and the agent's `SerialStarGazer` (reader thread + event loop) hands
each one over. Prints the process's CPU (reader, loop and this writer together) as a share
of one core, and the p50/p99 time from the write to the line reaching the waiting fix. Also
the frame cutter's throughput on 1 MB in memory (the link carries 0.96 kB/s at 9600 baud).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import os
import sys
import time
import tty
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robot_agent.stargazer_serial import FrameCutter, SerialStarGazer

LINE = "~^2I202|-80.00|+12.00|+4.00|240.00|I201|+10.00|+105.00|-3.00|240.00`"


async def measure(rate: float, seconds: float) -> tuple[float, list[float]]:
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        async with SerialStarGazer(os.ttyname(slave)) as sensor:
            while sensor.link != "connected":
                await asyncio.sleep(0.01)
            cpu, wall = time.process_time(), time.monotonic()
            latencies = []
            for _ in range(int(rate * seconds)):
                waiting = asyncio.create_task(sensor.stargazer_line(timeout=5.0))
                await asyncio.sleep(0)  # the fix is waiting before the line is sent
                start = time.monotonic()
                os.write(master, LINE.encode())
                if await waiting != LINE:
                    raise SystemExit("a line did not arrive intact")
                latencies.append(time.monotonic() - start)
                await asyncio.sleep(1 / rate)
            share = (time.process_time() - cpu) / (time.monotonic() - wall)
            return share, sorted(latencies)
    finally:
        for fd in (master, slave):
            with contextlib.suppress(OSError):
                os.close(fd)


def cutter_throughput() -> tuple[float, float]:
    data = (LINE + "\r\n").encode() * (1_000_000 // (len(LINE) + 2))
    start = time.process_time()
    frames = len(FrameCutter().feed(data))
    spent = time.process_time() - start
    return len(data) / spent, frames / spent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rates", default="10,50", help="lines a second, comma-separated")
    parser.add_argument("--seconds", type=float, default=5.0)
    args = parser.parse_args()
    for rate in (float(r) for r in args.rates.split(",")):
        share, lat = asyncio.run(measure(rate, args.seconds))
        p50, p99 = lat[len(lat) // 2], lat[min(len(lat) - 1, int(len(lat) * 0.99))]
        print(
            f"{rate:g} lines/s: CPU {100 * share:.1f} % of a core; write -> line "
            f"p50 {1000 * p50:.2f} ms, p99 {1000 * p99:.2f} ms ({len(lat)} lines)"
        )
    rate, frames = cutter_throughput()
    print(f"frame cutter: {rate / 1e6:.1f} MB/s, {frames:,.0f} frames/s")


if __name__ == "__main__":
    main()
