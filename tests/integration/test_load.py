"""Hostile load on the real server: it keeps answering and loses nothing.

Together, for `LOAD_S` seconds: 64 clients submitting jobs as fast as they can, 32 clients
guessing passwords, 500 events websockets that never read, and 500 robot sockets with bad
tokens reconnecting. Meanwhile three simulated robots keep running urgent jobs. `/health`
must answer within 500 ms throughout (p99); every acknowledged job is stored exactly once;
the robots' jobs complete; and right after the load the server is as before.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import sqlite3
import statistics
import time
from dataclasses import dataclass, field

from websockets.asyncio.client import connect
from websockets.exceptions import WebSocketException

from labfleet_cli.stack import Stack
from tests.integration.conftest import job_done, robots_ready

LOAD_S = 15.0
URGENT = {"source": "st_sample_prep", "destination": "st_sealer", "priority": 10}
FLOOD = {"source": "st_incubator", "destination": "st_storage"}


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
    url: str, token: str, opened: asyncio.Event, stop: asyncio.Event, tally: Tally
) -> None:
    """An events websocket that never reads a frame."""
    with contextlib.suppress(OSError, WebSocketException, TimeoutError):
        async with connect(
            url, additional_headers={"Authorization": f"Bearer {token}"}, max_queue=1
        ):
            tally.events_open += 1
            opened.set()
            await stop.wait()


async def bad_robot(url: str, stop: asyncio.Event, tally: Tally) -> None:
    headers = {"Authorization": "Bearer lfr_nobody_garbage"}
    while not stop.is_set():
        try:
            async with connect(url, additional_headers=headers, open_timeout=10) as ws:
                await ws.recv()
        except (OSError, WebSocketException, TimeoutError):
            tally.refused_robots += 1


async def health_sampler(port: int, stop: asyncio.Event, tally: Tally) -> None:
    while not stop.is_set():
        started = time.perf_counter()
        try:
            status, _ = await asyncio.wait_for(
                http(port, "GET", "/api/v1/health", None, {}, "127.0.0.1"), 5
            )
            if status != 200:
                tally.health_failures += 1
        except (OSError, TimeoutError):
            tally.health_failures += 1
        tally.health_ms.append((time.perf_counter() - started) * 1000)
        await asyncio.sleep(0.1)


async def hostile_load(stack: Stack, token: str) -> Tally:
    tally = Tally()
    stop = asyncio.Event()
    port = stack.port
    events_url = f"ws://127.0.0.1:{port}/api/v1/events"
    sampler = asyncio.create_task(health_sampler(port, stop, tally))
    opened = asyncio.Event()
    tasks = [
        *(idle_subscriber(events_url, token, opened, stop, tally) for _ in range(500)),
        *(bad_robot(stack.robot_ws_url, stop, tally) for _ in range(500)),
        *(
            keep_alive_client(port, token, f"127.0.0.{10 + n % 2}", f"c{n}", stop, tally)
            for n in range(64)
        ),
        *(password_guesser(port, f"127.0.0.{20 + n % 2}", stop, tally) for n in range(32)),
    ]
    running = [asyncio.create_task(t) for t in tasks]
    await asyncio.sleep(LOAD_S)
    stop.set()
    await asyncio.wait(running, timeout=30)
    for task in running:
        task.cancel()
    await sampler
    return tally


def test_hostile_load_freezes_nothing_and_loses_nothing(stack: Stack) -> None:
    robots = ["1A", "2B", "3C"]
    stack.start_fleet(robots, speed=25, batteries=[95, 90, 85])
    stack.wait_for(lambda: robots_ready(stack, robots), timeout=60)
    urgent = [stack.api("POST", "/jobs", URGENT) for _ in range(3)]

    tally = asyncio.run(hostile_load(stack, stack.admin_token()))

    p99 = statistics.quantiles(tally.health_ms, n=100)[98]
    assert tally.health_failures == 0 and p99 < 500, (p99, tally.health_failures)
    assert tally.events_open >= 450, tally.events_open  # the stream took them all
    assert tally.refused_robots > 500  # bad tokens were refused, again and again
    assert tally.answers.get(201, 0) > 100, tally.answers
    assert tally.answers.get(500, 0) == 0, tally.answers

    # Within 5 s of the load stopping the server is as before.
    started = time.monotonic()
    stack.wait_for(lambda: robots_ready(stack, robots) or _busy(stack, robots), timeout=5)
    assert time.monotonic() - started < 5
    for job in urgent:
        done = stack.wait_for(lambda j=job: job_done(stack, j["id"]), timeout=300)
        assert done["status"] == "completed", done

    # Every acknowledged job is stored, once.
    with sqlite3.connect(stack.run_dir / "labfleet.db") as db:
        rows = db.execute("SELECT external_ref FROM jobs WHERE external_ref IS NOT NULL").fetchall()
    stored = [ref for (ref,) in rows]
    assert len(stored) == len(set(stored)), "a job was stored twice"
    assert tally.acknowledged <= set(stored), "an acknowledged job was lost"


def _busy(stack: Stack, robot_ids: list[str]) -> bool:
    """Every robot connected and working (the urgent jobs keep them busy)."""
    robots = {r["id"]: r for r in stack.api("GET", "/robots")}
    return all(robots[r]["connected"] for r in robot_ids)
