"""Hostile load on the real server: /health latency while it is under attack.

Together, for `--seconds`: 64 clients submitting jobs as fast as they can, 32 clients
guessing passwords, 500 events websockets that never read, and 500 robot sockets with bad
tokens reconnecting at once after each refusal, while three simulated robots run jobs.
Prints /health p50/p99 (sampled every 100 ms by a process of its own) against the aim
(p99 < 500 ms), the answers by status, and the server's CPU. The test
tests/integration/test_load.py runs the same mix and asserts what must hold whatever the
timing: the server keeps answering, nothing acknowledged is lost, robots keep working.

    .venv/bin/python benchmarks/hostile_load.py [--seconds 15]
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import multiprocessing
import statistics
import tempfile
import time
import urllib.request
from dataclasses import dataclass, field
from multiprocessing.queues import Queue
from pathlib import Path

from websockets.asyncio.client import connect
from websockets.exceptions import WebSocketException

from labfleet_cli.stack import Stack

LOAD_S = 15.0
HEALTH_TIMEOUT_S = 10.0
URGENT = {"source": "st_sample_prep", "destination": "st_sealer", "priority": 10}
FLOOD = {"source": "st_incubator", "destination": "st_storage"}
ROBOTS = ["1A", "2B", "3C"]


@dataclass(frozen=True)
class Mix:
    """How many of each attacker run at once."""

    job_clients: int = 64
    guessers: int = 32
    events_sockets: int = 500
    bad_robots: int = 500


FULL = Mix()


@dataclass
class Tally:
    acknowledged: set[str] = field(default_factory=set)  # external refs answered 201
    answers: dict[int, int] = field(default_factory=dict)  # status -> count
    health_ms: list[float] = field(default_factory=list)
    health_failures: int = 0
    refused_robots: int = 0
    events_open: int = 0

    def answered(self, status: int) -> None:
        self.answers[status] = self.answers.get(status, 0) + 1


async def http(
    port: int, method: str, path: str, body: dict | None, headers: dict[str, str], source: str
) -> tuple[int, bytes]:
    """One HTTP/1.1 request on a fresh connection from `source` (a loopback address)."""
    reader, writer = await asyncio.open_connection("127.0.0.1", port, local_addr=(source, 0))
    try:
        data = json.dumps(body).encode() if body is not None else b""
        head = f"{method} {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n"
        head += "".join(f"{k}: {v}\r\n" for k, v in headers.items())
        head += f"Content-Type: application/json\r\nContent-Length: {len(data)}\r\n\r\n"
        writer.write(head.encode() + data)
        status_line = await reader.readline()
        rest = await reader.read()
        return int(status_line.split()[1]), rest
    finally:
        writer.close()
        with contextlib.suppress(Exception):
            await writer.wait_closed()


async def keep_alive_client(
    port: int, token: str, source: str, name: str, stop: asyncio.Event, tally: Tally
) -> None:
    """Submit jobs back to back on one keep-alive connection."""
    reader, writer = await asyncio.open_connection("127.0.0.1", port, local_addr=(source, 0))
    n = 0
    try:
        while not stop.is_set():
            n += 1
            ref = f"{name}-{n}"
            data = json.dumps({**FLOOD, "external_ref": ref}).encode()
            writer.write(
                (
                    f"POST /api/v1/jobs HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer {token}\r\n"
                    f"Idempotency-Key: {ref}\r\nContent-Type: application/json\r\n"
                    f"Content-Length: {len(data)}\r\n\r\n"
                ).encode()
                + data
            )
            head = await asyncio.wait_for(reader.readuntil(b"\r\n\r\n"), 30)
            lines = head.decode().split("\r\n")
            status = int(lines[0].split()[1])
            length = next(
                int(line.split(":")[1])
                for line in lines
                if line.lower().startswith("content-length")
            )
            await reader.readexactly(length)
            tally.answered(status)
            if status == 201:
                tally.acknowledged.add(ref)
    except (OSError, asyncio.IncompleteReadError, TimeoutError):
        tally.answered(-1)
    finally:
        writer.close()


async def password_guesser(port: int, source: str, stop: asyncio.Event, tally: Tally) -> None:
    while not stop.is_set():
        body = {"username": "admin", "password": "not-the-password"}
        try:
            status, _ = await http(port, "POST", "/api/v1/auth/token", body, {}, source)
        except OSError:
            status = -1
        tally.answered(status)


async def idle_subscriber(
    url: str, token: str, source: str, stop: asyncio.Event, tally: Tally
) -> None:
    """An events websocket that never reads a frame."""
    with contextlib.suppress(OSError, WebSocketException, TimeoutError):
        async with connect(
            url,
            additional_headers={"Authorization": f"Bearer {token}"},
            max_queue=1,
            local_addr=(source, 0),
        ):
            tally.events_open += 1
            await stop.wait()


async def bad_robot(url: str, source: str, stop: asyncio.Event, tally: Tally) -> None:
    headers = {"Authorization": "Bearer lfr_nobody_garbage"}
    while not stop.is_set():
        try:
            async with connect(
                url, additional_headers=headers, open_timeout=10, local_addr=(source, 0)
            ) as ws:
                await ws.recv()
        except (OSError, WebSocketException, TimeoutError):
            tally.refused_robots += 1


def sample_health(port: int, seconds: float, results: Queue) -> None:  # type: ignore[type-arg]
    """GET /health every 100 ms for `seconds` (a process of its own: the load generators'
    busy event loop must not delay the measurement); puts (latencies in ms, failures)."""
    latencies, failures = [], 0
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        started = time.perf_counter()
        try:
            with urllib.request.urlopen(
                f"http://127.0.0.1:{port}/api/v1/health", timeout=HEALTH_TIMEOUT_S
            ):
                pass
        except OSError:
            failures += 1
        latencies.append((time.perf_counter() - started) * 1000)
        time.sleep(0.1)
    results.put((latencies, failures))


async def hostile_load(stack: Stack, token: str, seconds: float = LOAD_S, mix: Mix = FULL) -> Tally:
    """Run the hostile `mix` against `stack` for `seconds`; what happened."""
    tally = Tally()
    stop = asyncio.Event()
    port = stack.port
    events_url = f"ws://127.0.0.1:{port}/api/v1/events"
    results: Queue = multiprocessing.get_context("spawn").Queue()
    sampler = multiprocessing.get_context("spawn").Process(
        target=sample_health, args=(port, seconds, results)
    )
    sampler.start()
    # The crowd comes from many addresses (browsers and robots do); the monitoring that
    # samples /health from 127.0.0.1 is not one of them.
    tasks = [
        *(
            idle_subscriber(events_url, token, f"127.0.1.{n % 10}", stop, tally)
            for n in range(mix.events_sockets)
        ),
        *(
            bad_robot(stack.robot_ws_url, f"127.0.2.{n % 10}", stop, tally)
            for n in range(mix.bad_robots)
        ),
        *(
            keep_alive_client(port, token, f"127.0.3.{n % 2}", f"c{n}", stop, tally)
            for n in range(mix.job_clients)
        ),
        *(password_guesser(port, f"127.0.4.{n % 2}", stop, tally) for n in range(mix.guessers)),
    ]
    running = [asyncio.create_task(t) for t in tasks]
    await asyncio.sleep(seconds)
    stop.set()
    await asyncio.wait(running, timeout=30)
    for task in running:
        task.cancel()
    tally.health_ms, tally.health_failures = await asyncio.to_thread(results.get, True, 60)
    sampler.join(10)
    return tally


def server_cpu_seconds(pid: int) -> float:
    """User + system CPU of all the server's threads so far."""
    total = 0.0
    for stat in Path(f"/proc/{pid}/task").glob("*/stat"):
        fields = stat.read_text().rsplit(")", 1)[1].split()
        total += (int(fields[11]) + int(fields[12])) / 100.0
    return total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=LOAD_S, help="length of the attack")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp, Stack(Path(tmp)) as stack:
        stack.start_fleet(ROBOTS, speed=25, batteries=[95, 90, 85])
        stack.wait_for(lambda: all(r["connected"] for r in stack.api("GET", "/robots")), 60)
        for _ in range(3):
            stack.api("POST", "/jobs", URGENT)
        pid = stack.processes["server"].pid
        cpu0, t0 = server_cpu_seconds(pid), time.monotonic()
        tally = asyncio.run(hostile_load(stack, stack.admin_token(), args.seconds))
        cpu = (server_cpu_seconds(pid) - cpu0) / (time.monotonic() - t0)
    health = sorted(tally.health_ms)
    p50 = statistics.median(health)
    p99 = health[min(len(health) - 1, int(0.99 * len(health)))]
    met = "met" if p99 < 500 and not tally.health_failures else "NOT MET"
    print(f"hostile load, {args.seconds:g} s, 2 cores shared with the load generator")
    print(
        f"  /health p50 {p50:.0f} ms, p99 {p99:.0f} ms over {len(health)} probes, "
        f"{tally.health_failures} failed   aim p99 < 500 ms: {met}"
    )
    print(f"  answers by status: {dict(sorted(tally.answers.items()))}")
    print(
        f"  jobs acknowledged: {len(tally.acknowledged)}; events sockets open: "
        f"{tally.events_open}; bad robot connections refused: {tally.refused_robots}"
    )
    print(f"  server CPU: {100 * cpu:.0f} % of a core")


if __name__ == "__main__":
    main()
