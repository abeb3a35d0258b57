"""Dispatch latency: job POST -> assignment received by the robot, with 3 connected robots.

Runs the real server process; the robots are protocol-level clients on the real robot
websocket (no motion), so the figure is the RRC's own latency. Prints p50 and p99.
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import tempfile
import time
from pathlib import Path

from websockets.asyncio.client import connect

from labfleet_cli.stack import Stack
from robot_agent import protocol as p

ROBOTS = {"1A": 90.0, "2B": 80.0, "3C": 70.0}
STATIONS = [("st_sample_prep", "st_centrifuge"), ("st_incubator", "st_sealer")]


async def robot(stack: Stack, robot_id: str, battery: float, received: dict[int, float]) -> None:
    """A robot that takes each job, and finishes it at once so it is free again."""
    headers = {"Authorization": f"Bearer {stack.robot_tokens[robot_id]}"}
    async with connect(stack.robot_ws_url, additional_headers=headers) as ws:
        seq = 0

        def nxt() -> int:
            nonlocal seq
            seq += 1
            return seq

        async def state() -> None:
            await ws.send(
                p.dump(
                    p.State(
                        seq=nxt(),
                        status="idle",
                        pose=p.Pose(x=13, y=3.5, theta=0, floor=2, landmark=None),
                        batteries=[
                            p.Battery(name="main", percent=battery),
                            p.Battery(name="aux", percent=battery),
                        ],
                        map_version=1,
                    )
                )
            )

        await ws.send(p.dump(p.Hello(seq=nxt(), robot_id=robot_id, map_version=1)))
        await state()
        async for raw in ws:
            message = p.parse_to_agent(raw)
            if isinstance(message, p.AssignJob):
                received[message.job_id] = time.perf_counter()
                await ws.send(p.dump(p.Ack(seq=nxt(), ack_seq=message.seq)))
                for n, kind in enumerate(("accepted", "started", "finished"), start=1):
                    await ws.send(
                        p.dump(p.JobEvent(seq=nxt(), job_id=message.job_id, event_seq=n, kind=kind))
                    )
                await state()


async def measure(stack: Stack, jobs: int) -> list[float]:
    received: dict[int, float] = {}
    tasks = [asyncio.create_task(robot(stack, rid, b, received)) for rid, b in ROBOTS.items()]
    await asyncio.sleep(1.5)
    latencies = []
    for k in range(jobs):
        source, destination = STATIONS[k % len(STATIONS)]
        t0 = time.perf_counter()
        job = await asyncio.to_thread(
            stack.api, "POST", "/jobs", {"source": source, "destination": destination}
        )
        while job["id"] not in received:
            await asyncio.sleep(0.0005)
        latencies.append((received[job["id"]] - t0) * 1000)
        await asyncio.sleep(0.05)  # let the robot report idle again
    for t in tasks:
        t.cancel()
    return latencies


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--jobs", type=int, default=100)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp, Stack(Path(tmp)) as stack:
        stack.env["LABFLEET_LIVE_VIEW_ENABLED"] = "false"
        stack.start_server()
        for rid in ROBOTS:
            stack.add_robot(rid)
        lat = sorted(asyncio.run(measure(stack, args.jobs)))
    p50 = statistics.median(lat)
    p99 = lat[min(len(lat) - 1, int(0.99 * len(lat)))]
    print(f"dispatch latency, {len(lat)} jobs, 3 robots: p50 {p50:.1f} ms, p99 {p99:.1f} ms")


if __name__ == "__main__":
    main()
