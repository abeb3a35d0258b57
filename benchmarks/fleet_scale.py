"""Fleet scale: many fake robots on the real agent protocol against a real server.

Starts the server with `labfleet_cli.stack.Stack` (a fresh SQLite database per scenario,
or `--database-url`; live view off unless `--live-view`), registers robots over REST and
then drives it from this process and two helpers:

- fake robots (this process, asyncio + `websockets`): each connects to
  `/api/v1/robots/ws` with its own token, says `hello`, sends `state` at `--rate` Hz
  (idle, a pose on the floor-2 backbone of the sample building, two batteries; start
  times staggered over the period) and answers `assign_job` with `ack` and the job events
  `accepted`, `started`, `finished` (event_seq 1..3), staying idle. State messages are
  formatted from pre-built string pieces and written as ready masked frames by one timer
  loop (with `--robot-compression deflate` they go through websockets' own send, as the
  agent's do, at several times the client CPU). A robot counts as connected once the
  server has answered its hello with `welcome`.
- an observer process: one subscriber on `/api/v1/events` (one event per frame, or
  batched `{"type": "events", "events": [...]}` frames, and a `snapshot` at any time) and
  a `/health` sampler (every 100 ms).
- a load process (REST throughput only): `--clients` keep-alive HTTP/1.1 connections
  POSTing jobs as a LIMS API key would.

How each figure is measured
- telemetry -> subscriber: robot k's n-th state carries pose.x = 12.00 + (n mod 1000) cm,
  a value that survives any rounding to centimetres. The robot keeps the wall-clock send
  time of every state; the subscriber keeps (robot, pose.x, arrival time) of every robot
  event (and every robot in a snapshot). Afterwards each arrival is matched to the newest
  send with that pose.x before it, so latency = arrival - send (same machine clock, up to
  100 s unambiguous). Only states sent inside the measured window count; a state whose
  pose never reached the subscriber (coalesced away or lost) counts against the
  "delivered fraction"; latency percentiles are over the delivered ones (first arrival).
  Where the robot event carries `last_seen` (the server's receive time today), the
  latency is also split into robot -> server and server -> subscriber.
- dispatch: POST /jobs (one job at a time) -> the fake robot reads its `assign_job`;
  both timestamps in this process. Measured with 3 robots and during the telemetry run.
- REST throughput: 201 answers per second over `--duration`, per 10 s window (by answer
  time), last window / first window, latency p50/p99 per request, answers by status.
- /health: GET every 100 ms from the observer, per scenario, p50/p99/max and failures.
- server CPU: utime+stime (/proc/<pid>/stat) of the server process and its children over
  the measured window, in % of one core; RSS: VmRSS of the same processes (sum). Also
  the time its threads were ready but waited for a CPU (/proc/<pid>/task/*/schedstat):
  high values mean other work on the machine spoiled the figures.
- /jobs page: 100,000 jobs (with their events) are written straight into the database
  (after `alembic upgrade`) before the server starts; then 50 timed GET requests each.
- RSS soak (`--soak`): `--soak-robots` robots at 10 Hz plus a job a second for
  `--soak-minutes`; RSS every 10 s after a warm-up; flat if every sample is within
  ±10 % of the first.
- client load: the CPU of each benchmark process over the window and its event-loop lag,
  so the report says whether the client, not the server, was the limit.

Examples
    PYTHONPATH=$PWD python benchmarks/fleet_scale.py                 # the whole aim set
    PYTHONPATH=$PWD python benchmarks/fleet_scale.py --robots 50 --duration 10 \\
        --clients 8 --seed-jobs 5000 --dispatch-jobs 30
    PYTHONPATH=$PWD python benchmarks/fleet_scale.py --scenarios soak --soak-minutes 10

Exit status 0 whether or not the aims are met; 1 when a scenario could not run.
"""

from __future__ import annotations

import argparse
import array
import asyncio
import bisect
import collections
import contextlib
import hashlib
import json
import math
import multiprocessing as mp
import operator
import os
import random
import secrets
import shutil
import struct
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Coroutine, Iterable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import ConnectionClosed, InvalidHandshake
from websockets.protocol import State as WsState

try:
    from websockets.speedups import apply_mask
except ImportError:  # pragma: no cover - the C extension is in the wheel
    from websockets.utils import apply_mask

from labfleet_cli.stack import Stack
from robot_agent import protocol as p

SCENARIOS = ("dispatch", "telemetry", "throughput", "jobs-page", "soak")
DEFAULT_SCENARIOS = ("dispatch", "telemetry", "throughput", "jobs-page")

# Poses: the floor-2 backbone of the sample building runs along y = 5 m from x = 10 m to
# 35 m in the building frame (floor reference (10, 5)); robots "drive" 1 cm per message.
POSE_X0 = 12.0
POSE_STEPS = 1000  # distinct pose.x values (cm); 100 s at 10 Hz before they repeat
POSE_Y = 5.0
POSE_XS = [f"{POSE_X0 + i / 100:.2f}" for i in range(POSE_STEPS)]
PROBE_PAIRS = [("st_sample_prep", "st_centrifuge"), ("st_incubator", "st_sealer")]

# ---------------------------------------------------------------- small helpers


def pct(values: Iterable[float], q: float) -> float | None:
    """Nearest-rank percentile (q in 0..1) or None without values."""
    data = sorted(values)
    if not data:
        return None
    return data[max(0, min(len(data) - 1, math.ceil(q * len(data)) - 1))]


def summary_ms(values: list[float]) -> dict[str, Any]:
    return {
        "n": len(values),
        "p50": pct(values, 0.50),
        "p99": pct(values, 0.99),
        "max": max(values) if values else None,
    }


def new_loop_runner() -> asyncio.Runner:
    try:
        import uvloop
    except ImportError:  # pragma: no cover - the venv has it
        return asyncio.Runner()
    return asyncio.Runner(loop_factory=uvloop.new_event_loop)


def run_async(coro: Coroutine[Any, Any, Any]) -> Any:
    with new_loop_runner() as runner:
        return runner.run(coro)


class LagMonitor:
    """How late a 10 ms timer fires on this event loop (the client's own congestion)."""

    def __init__(self) -> None:
        self.lags: list[float] = []
        self._task: asyncio.Task[None] | None = None

    def start(self) -> None:
        self._task = asyncio.create_task(self._run())

    async def _run(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            t = loop.time()
            await asyncio.sleep(0.01)
            self.lags.append((loop.time() - t - 0.01) * 1000)

    def stop(self) -> dict[str, Any]:
        if self._task:
            self._task.cancel()
        return summary_ms(self.lags)


# ---------------------------------------------------------------- raw HTTP/1.1 client


class Http:
    """A minimal keep-alive HTTP/1.1 client (much cheaper per request than httpx)."""

    def __init__(self, host: str, port: int, token: str | None = None) -> None:
        self.host, self.port = host, port
        self.token = token
        self.reader: asyncio.StreamReader | None = None
        self.writer: asyncio.StreamWriter | None = None

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
        self.reader = self.writer = None

    def build(self, method: str, path: str, body: bytes | None = None) -> bytes:
        lines = [f"{method} {path} HTTP/1.1", f"Host: {self.host}:{self.port}"]
        if self.token:
            lines.append(f"Authorization: Bearer {self.token}")
        if body is not None:
            lines += ["Content-Type: application/json", f"Content-Length: {len(body)}"]
        return ("\r\n".join(lines) + "\r\n\r\n").encode() + (body or b"")

    async def send(self, request: bytes, timeout: float = 10.0) -> tuple[int, bytes]:
        """Send pre-built `request`; (status, body). A stale keep-alive is retried once."""
        for attempt in (0, 1):
            reused = self.writer is not None
            try:
                if self.writer is None:
                    self.reader, self.writer = await asyncio.wait_for(
                        asyncio.open_connection(self.host, self.port), timeout
                    )
                return await asyncio.wait_for(self._roundtrip(request), timeout)
            except (ConnectionError, asyncio.IncompleteReadError) as exc:
                self.close()
                if not reused or attempt:
                    raise ConnectionError(str(exc)) from None
            except BaseException:
                self.close()
                raise
        raise AssertionError("unreachable")

    async def request(
        self, method: str, path: str, body: Any = None, timeout: float = 10.0
    ) -> tuple[int, bytes]:
        data = json.dumps(body).encode() if body is not None else None
        return await self.send(self.build(method, path, data), timeout)

    async def _roundtrip(self, request: bytes) -> tuple[int, bytes]:
        assert self.reader is not None and self.writer is not None
        self.writer.write(request)
        head = await self.reader.readuntil(b"\r\n\r\n")
        lines = head.decode("latin-1").split("\r\n")
        status = int(lines[0].split(" ", 2)[1])
        headers = {}
        for line in lines[1:]:
            name, _, value = line.partition(":")
            headers[name.strip().lower()] = value.strip().lower()
        if "content-length" in headers:
            body = await self.reader.readexactly(int(headers["content-length"]))
        elif headers.get("transfer-encoding") == "chunked":
            parts = []
            while True:
                size = int((await self.reader.readuntil(b"\r\n")).split(b";")[0], 16)
                if size == 0:
                    await self.reader.readuntil(b"\r\n")
                    break
                parts.append(await self.reader.readexactly(size))
                await self.reader.readexactly(2)
            body = b"".join(parts)
        else:
            body = await self.reader.read()
            headers["connection"] = "close"
        if headers.get("connection") == "close":
            self.close()
        return status, body


# ---------------------------------------------------------------- the server under test


@dataclass
class BenchStack(Stack):
    """A Stack whose server can use another database, log level and live-view setting."""

    database_url: str | None = None
    live_view: bool = False
    log_level: str = "info"

    def server_env(self) -> dict[str, str]:
        env = super().server_env()
        if self.database_url:
            env["LABFLEET_DATABASE_URL"] = self.database_url
        env["LABFLEET_LIVE_VIEW_ENABLED"] = "true" if self.live_view else "false"
        return env

    @property
    def db_url(self) -> str:
        return self.server_env()["LABFLEET_DATABASE_URL"]

    def start_server(self, timeout: float = 120.0) -> None:
        args = ["serve", "--host", "127.0.0.1", "--port", str(self.port)]
        args += ["--log-level", self.log_level]
        if not self.live_view:
            args.append("--no-live-view")
        self._spawn("server", args, env=self.server_env())
        self.wait_healthy(timeout)


class ServerProcesses:
    """CPU time and RSS of the server process and all its descendants, from /proc."""

    CLK_TCK = os.sysconf("SC_CLK_TCK")

    def __init__(self, root_pid: int) -> None:
        self.root = root_pid
        self._tree: list[int] = []
        self._tree_at = -math.inf

    def pids(self) -> list[int]:
        """The server and its descendants (the tree is looked up again every 10 s)."""
        if time.monotonic() - self._tree_at > 10:
            self._tree = self._find_tree()
            self._tree_at = time.monotonic()
        return self._tree

    def _find_tree(self) -> list[int]:
        children: dict[int, list[int]] = collections.defaultdict(list)
        for entry in os.listdir("/proc"):
            if not entry.isdigit():
                continue
            try:
                with open(f"/proc/{entry}/stat") as f:
                    ppid = int(f.read().rpartition(")")[2].split()[1])
            except (OSError, ValueError, IndexError):
                continue
            children[ppid].append(int(entry))
        found, todo = [], [self.root]
        while todo:
            pid = todo.pop()
            found.append(pid)
            todo += children.get(pid, [])
        return found

    def cpu_seconds(self) -> float:
        total = 0
        for pid in self.pids():
            try:
                with open(f"/proc/{pid}/stat") as f:
                    fields = f.read().rpartition(")")[2].split()
                total += int(fields[11]) + int(fields[12])
            except (OSError, ValueError, IndexError):
                continue
        return total / self.CLK_TCK

    def runqueue_wait_s(self) -> float:
        """Seconds the server's threads were ready to run but waited for a CPU (schedstat)."""
        total = 0
        for pid in self.pids():
            with contextlib.suppress(OSError):
                for task in os.listdir(f"/proc/{pid}/task"):
                    with (
                        contextlib.suppress(OSError, ValueError, IndexError),
                        open(f"/proc/{pid}/task/{task}/schedstat") as f,
                    ):
                        total += int(f.read().split()[1])
        return total / 1e9

    def rss_mb(self) -> float:
        total = 0
        for pid in self.pids():
            try:
                with open(f"/proc/{pid}/status") as f:
                    for line in f:
                        if line.startswith("VmRSS:"):
                            total += int(line.split()[1])
                            break
            except (OSError, ValueError):
                continue
        return total / 1024


# ---------------------------------------------------------------- fake robots


STATE_HEAD = '{"type":"state","seq":'
STATE_TS = ',"ts":'
STATE_POSE = ',"status":"idle","pose":{"x":'


class FakeRobot:
    """One robot on the real protocol; `sends` holds the send time of every state."""

    def __init__(
        self, fleet: Fleet, index: int, robot_id: str, token: str, batteries: tuple[float, float]
    ) -> None:
        self.fleet = fleet
        self.index = index
        self.robot_id = robot_id
        self.token = token
        self.seq = 0
        self.ws: ClientConnection | None = None
        self.welcomed = False
        self.sends = array.array("d")
        self.map_version = fleet.map_version
        self.done: dict[int, int] = {}  # job id -> last event_seq sent
        main, aux = batteries
        self.tail = (
            f',"y":{POSE_Y},"theta":0.0,"floor":2,"landmark":null,"inferred":false}},'
            f'"batteries":[{{"name":"main","percent":{main},"charging":false}},'
            f'{{"name":"aux","percent":{aux},"charging":false}}],'
            f'"map_version":{fleet.map_version},"charger":"{fleet.charger_of(index)}"}}'
        )

    def next_seq(self) -> int:
        self.seq += 1
        return self.seq

    def send_state_frame(self) -> bool:
        """Write the next state as one masked text frame straight to the socket.

        The same bytes `ws.send` would write without compression, for a fraction of its
        CPU; websockets' own writes (hello, job events, pongs) are whole frames on the same
        transport, so they never interleave. A socket the server does not drain is not fed
        (soft state: the message is skipped and counted).
        """
        ws = self.ws
        if ws is None or ws.protocol.state is not WsState.OPEN:
            return False
        transport = ws.transport
        if transport.is_closing():
            return False
        if transport.get_write_buffer_size() > 256 * 1024:
            self.fleet.unsent_backlog += 1
            return False
        payload = self.state_text().encode()
        size = len(payload)
        mask = random.randbytes(4)
        if size < 126:
            header = bytes((0x81, 0x80 | size))
        else:
            header = struct.pack("!BBH", 0x81, 0x80 | 126, size)
        transport.write(header + mask + apply_mask(payload, mask))
        return True

    def state_text(self) -> str:
        """The next state message, its send time recorded (pose.x encodes the count)."""
        n = len(self.sends)
        t = time.time()
        self.sends.append(t)
        self.seq += 1
        x = POSE_XS[n % POSE_STEPS]
        return f"{STATE_HEAD}{self.seq}{STATE_TS}{t:.6f}{STATE_POSE}{x}{self.tail}"

    async def run(self) -> None:
        """Connect, hello, answer the server; reconnect like the agent if the link drops."""
        fleet = self.fleet
        delay = 0.2
        while not fleet.stopping:
            try:
                async with connect(
                    fleet.ws_url,
                    additional_headers={"Authorization": f"Bearer {self.token}"},
                    max_size=p.MAX_MESSAGE_BYTES,
                    compression=fleet.compression,
                    open_timeout=60,
                ) as ws:
                    hello = p.Hello(
                        seq=self.next_seq(),
                        robot_id=self.robot_id,
                        agent_version="fleet-bench",
                        map_version=self.map_version,
                        active_jobs=[j for j, s in self.done.items() if s < 3],
                    )
                    await ws.send(p.dump(hello))
                    self.ws = ws  # states flow from now on, as the agent's do
                    delay = 0.2
                    try:
                        async for raw in ws:
                            try:
                                await self.on_message(ws, raw)
                            except (ValueError, KeyError, TypeError) as exc:
                                fleet.problems[f"robot: bad message {type(exc).__name__}"] += 1
                    finally:
                        self.ws = None
                        if self.welcomed:
                            self.welcomed = False
                            fleet.connected -= 1
            except (OSError, ConnectionClosed, InvalidHandshake, TimeoutError) as exc:
                if not fleet.stopping:
                    fleet.problems[f"robot link: {type(exc).__name__}"] += 1
            if fleet.stopping:
                return
            fleet.reconnects += 1
            await asyncio.sleep(delay * (0.5 + random.random()))
            delay = min(delay * 2, 5.0)

    async def on_message(self, ws: ClientConnection, raw: str | bytes) -> None:
        received = time.time()
        message = json.loads(raw)
        kind = message.get("type")
        if kind == "assign_job":
            job_id = int(message["job_id"])
            self.fleet.assigned.setdefault(job_id, received)
            await ws.send(p.dump(p.Ack(seq=self.next_seq(), ack_seq=message["seq"])))
            for n, event in enumerate(("accepted", "started", "finished"), start=1):
                await ws.send(
                    p.dump(p.JobEvent(seq=self.next_seq(), job_id=job_id, event_seq=n, kind=event))
                )
            self.done[job_id] = 3
            self.fleet.finished[job_id] = time.time()
        elif kind == "welcome":
            if not self.welcomed:  # connected = the server has taken the hello
                self.welcomed = True
                self.fleet.connected += 1
        elif kind == "map":
            self.map_version = int(message["map_version"])
            await ws.send(p.dump(p.MapAck(seq=self.next_seq(), map_version=self.map_version)))
        elif kind == "cancel_job":
            job_id = int(message["job_id"])
            await ws.send(p.dump(p.Ack(seq=self.next_seq(), ack_seq=message["seq"])))
            if self.done.get(job_id, 0) < 3:
                event_seq = self.done.get(job_id, 0) + 1
                await ws.send(
                    p.dump(
                        p.JobEvent(
                            seq=self.next_seq(),
                            job_id=job_id,
                            event_seq=event_seq,
                            kind="cancelled",
                        )
                    )
                )
                self.done[job_id] = 3
        elif kind == "return_payload":
            await ws.send(p.dump(p.Ack(seq=self.next_seq(), ack_seq=message["seq"])))
            await ws.send(
                p.dump(
                    p.JobEvent(
                        seq=self.next_seq(),
                        job_id=int(message["job_id"]),
                        event_seq=int(message["event_seq_from"]),
                        kind="returned",
                    )
                )
            )
        elif kind == "error":
            self.fleet.problems[f"server error reply: {message.get('code')}"] += 1


class Fleet:
    """All fake robots of one scenario and the one timer loop that sends their states."""

    def __init__(
        self,
        ws_url: str,
        robots: list[tuple[str, str]],
        rate_hz: float,
        map_version: int,
        compression: str | None,
    ) -> None:
        self.ws_url = ws_url
        self.rate_hz = rate_hz
        self.map_version = map_version
        self.compression = compression
        self.stopping = False
        self.connected = 0
        self.reconnects = 0
        self.skipped_rounds = 0
        self.unsent_backlog = 0  # states not written: the server was not reading the socket
        self.problems: collections.Counter[str] = collections.Counter()
        self.assigned: dict[int, float] = {}  # job id -> time the robot read assign_job
        self.finished: dict[int, float] = {}
        self.robots = [
            FakeRobot(self, i, rid, token, self.batteries_of(i))
            for i, (rid, token) in enumerate(robots)
        ]
        self._tasks: list[asyncio.Task[None]] = []

    @staticmethod
    def batteries_of(index: int) -> tuple[float, float]:
        return 40.0 + (index * 37) % 59, 45.0 + (index * 53) % 54

    @staticmethod
    def charger_of(index: int) -> str:
        return "ch_2a" if index % 2 == 0 else "ch_2b"

    async def start(self, timeout: float) -> tuple[int, float]:
        """Connect every robot (staggered), each sending as soon as it is connected.

        Returns (robots connected, seconds until all were or `timeout` passed). A server
        that cannot take them all in time is measured with those it took; none is an error.
        """
        t0 = time.monotonic()
        for k, robot in enumerate(self.robots):
            self._tasks.append(asyncio.create_task(robot.run()))
            if k % 25 == 24:
                await asyncio.sleep(0.02)
        self._tasks.append(asyncio.create_task(self._send_loop()))
        while self.connected < len(self.robots) and time.monotonic() - t0 < timeout:
            await asyncio.sleep(0.05)
        if self.robots and not self.connected:
            raise TimeoutError(f"no robot connected within {timeout:.0f} s: {dict(self.problems)}")
        return self.connected, time.monotonic() - t0

    async def _send_loop(self) -> None:
        """Every robot once per period, spread over 5 ms slots; late rounds are skipped."""
        if not self.robots:
            return
        loop = asyncio.get_running_loop()
        period = 1.0 / self.rate_hz
        slots = max(1, min(len(self.robots), round(period / 0.005)))
        groups = [self.robots[i::slots] for i in range(slots)]
        slot_s = period / slots
        due = loop.time()
        n = 0
        raw = self.compression is None
        while not self.stopping:
            for robot in groups[n % slots]:
                if raw:
                    robot.send_state_frame()
                    continue
                ws = robot.ws
                if ws is None:
                    continue
                try:
                    await ws.send(robot.state_text())  # compressed by websockets
                except ConnectionClosed:
                    robot.sends.pop()  # never left; the robot task reconnects
            n += 1
            due += slot_s
            delay = due - loop.time()
            if delay < -period:  # a whole period behind: soft state, skip rather than burst
                self.skipped_rounds += 1
                due = loop.time()
                delay = 0
            await asyncio.sleep(max(0.0, delay))

    async def stop(self) -> None:
        self.stopping = True
        closing = [r.ws.close() for r in self.robots if r.ws is not None]
        if closing:
            with contextlib.suppress(Exception):
                await asyncio.wait_for(asyncio.gather(*closing, return_exceptions=True), 5)
        for robot in self.robots:
            if robot.ws is not None:
                robot.ws.transport.abort()
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task

    def sent_between(self, t0: float, t1: float) -> int:
        return sum(
            bisect.bisect_right(r.sends, t1) - bisect.bisect_left(r.sends, t0) for r in self.robots
        )


# ---------------------------------------------------------------- observer process


def observer_main(conn: Any, cfg: dict[str, Any]) -> None:
    """Child process: events subscriber and /health sampler until told to stop."""
    try:
        result = run_async(_observer(conn, cfg))
    except BaseException as exc:  # report, do not hang the parent
        conn.send(("error", f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"))
        return
    conn.send(("result", result))


async def _observer(conn: Any, cfg: dict[str, Any]) -> dict[str, Any]:
    try:
        import msgspec

        loads: Callable[[Any], Any] = msgspec.json.decode
    except ImportError:  # pragma: no cover
        loads = json.loads
    ids = {rid: i for i, rid in enumerate(cfg["robot_ids"])}
    last_k = [-1] * len(ids)
    rec_robot, rec_k = array.array("i"), array.array("i")
    rec_t, rec_seen = array.array("d"), array.array("d")
    stats: collections.Counter[str] = collections.Counter()
    closes: list[str] = []
    snapshot_times: list[float] = []
    ready = asyncio.Event()
    seen_cache: dict[str, float] = {}

    def last_seen_epoch(value: Any) -> float:
        if not isinstance(value, str):
            return math.nan
        cached = seen_cache.get(value)
        if cached is None:
            try:
                cached = datetime.fromisoformat(value).timestamp()
            except ValueError:
                cached = math.nan
            if len(seen_cache) > 100_000:
                seen_cache.clear()
            seen_cache[value] = cached
        return cached

    def robot(data: Any, t: float) -> None:
        if not isinstance(data, dict):
            return
        index = ids.get(data.get("id"))
        pose = data.get("pose")
        if (
            index is None
            or not isinstance(pose, dict)
            or not isinstance(pose.get("x"), float | int)
        ):
            return
        k = round((pose["x"] - POSE_X0) * 100) % POSE_STEPS
        if last_k[index] == k:
            stats["robot events repeating a pose"] += 1
            return
        last_k[index] = k
        rec_robot.append(index)
        rec_k.append(k)
        rec_t.append(t)
        rec_seen.append(last_seen_epoch(data.get("last_seen")))

    def event(item: Any, t: float) -> None:
        kind = item.get("type") if isinstance(item, dict) else None
        stats[f"event {kind}"] += 1
        if kind == "robot":
            robot(item.get("robot"), t)

    async def subscriber() -> None:
        url = f"ws://{cfg['host']}:{cfg['port']}/api/v1/events"
        headers = {"Authorization": f"Bearer {cfg['token']}"}
        while True:
            t_connect = time.monotonic()
            try:
                async with connect(
                    url, additional_headers=headers, max_size=None, compression=cfg["compression"]
                ) as ws:
                    stats["subscriber connects"] += 1
                    async for raw in ws:
                        t = time.time()
                        stats["frames"] += 1
                        stats["bytes"] += len(raw)
                        frame = loads(raw)
                        kind = frame.get("type") if isinstance(frame, dict) else None
                        if kind == "snapshot":
                            stats["snapshots"] += 1
                            if not ready.is_set():
                                snapshot_times.append((time.monotonic() - t_connect) * 1000)
                            for data in frame.get("robots") or []:
                                robot(data, t)
                            ready.set()
                        elif kind == "events":
                            stats["batched frames"] += 1
                            events = frame.get("events") or []
                            stats["max events per frame"] = max(
                                stats["max events per frame"], len(events)
                            )
                            for item in events:
                                event(item, t)
                        else:
                            event(frame, t)
                    closes.append(f"closed {ws.close_code}")
            except ConnectionClosed as exc:
                closes.append(f"closed {exc.rcvd.code if exc.rcvd else 'abnormally'}")
            except (OSError, InvalidHandshake, TimeoutError) as exc:
                closes.append(f"{type(exc).__name__}")
            await asyncio.sleep(0.2)

    health: list[tuple[float, float, int]] = []

    async def sampler() -> None:
        http = Http(cfg["host"], cfg["port"])
        request = http.build("GET", "/api/v1/health")
        loop = asyncio.get_running_loop()
        due = loop.time()
        while True:
            t0 = time.perf_counter()
            try:
                status, _ = await http.send(request, timeout=5.0)
            except TimeoutError:
                status = -1
            except (OSError, ValueError):
                status = -2
            health.append((time.time(), (time.perf_counter() - t0) * 1000, status))
            due += cfg["health_interval"]
            if due < loop.time():
                due = loop.time()
            await asyncio.sleep(due - loop.time())

    lag = LagMonitor()
    lag.start()
    tasks = [asyncio.create_task(subscriber()), asyncio.create_task(sampler())]
    try:
        await asyncio.wait_for(ready.wait(), 60)
    except TimeoutError:
        conn.send(("error", "no snapshot from /api/v1/events within 60 s"))
        raise
    conn.send(("ready", None))
    cpu0, wall0 = time.process_time(), time.time()
    command = await asyncio.to_thread(conn.recv)
    cpu = time.process_time() - cpu0
    wall = time.time() - wall0
    for task in tasks:
        task.cancel()
    await asyncio.gather(*tasks, return_exceptions=True)
    assert command == "stop"
    return {
        "robot": rec_robot,
        "k": rec_k,
        "t": rec_t,
        "seen": rec_seen,
        "stats": dict(stats),
        "closes": closes,
        "snapshot_ms": snapshot_times,
        "health": health,
        "cpu_pct": 100 * cpu / wall if wall else None,
        "lag": lag.stop(),
    }


class Observer:
    """Parent side of the observer process."""

    def __init__(self, stack: BenchStack, robot_ids: list[str], compression: str | None) -> None:
        ctx = mp.get_context("spawn")
        self.conn, child = ctx.Pipe()
        cfg = {
            "host": "127.0.0.1",
            "port": stack.port,
            "token": stack.admin_token(),
            "robot_ids": robot_ids,
            "compression": compression,
            "health_interval": 0.1,
        }
        self.process = ctx.Process(target=observer_main, args=(child, cfg), daemon=True)

    async def start(self) -> None:
        self.process.start()
        kind, detail = await asyncio.wait_for(asyncio.to_thread(self.conn.recv), 120)
        if kind != "ready":
            raise RuntimeError(f"observer: {detail}")

    async def stop(self) -> dict[str, Any]:
        self.conn.send("stop")
        kind, detail = await asyncio.wait_for(asyncio.to_thread(self.conn.recv), 120)
        self.process.join(10)
        if kind != "result":
            raise RuntimeError(f"observer: {detail}")
        return dict(detail)

    def kill(self) -> None:
        if self.process.is_alive():
            self.process.kill()


# ---------------------------------------------------------------- load process


def load_main(conn: Any, cfg: dict[str, Any]) -> None:
    conn.send(("ready", None))
    conn.recv()  # go
    try:
        result = run_async(_load(cfg))
    except BaseException as exc:
        conn.send(("error", f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"))
        return
    conn.send(("result", result))


async def _load(cfg: dict[str, Any]) -> dict[str, Any]:
    """`clients` connections POSTing jobs back to back for `duration` seconds."""
    pairs = cfg["pairs"]
    done_t, latency = array.array("d"), array.array("d")
    status_of = array.array("i")
    lag = LagMonitor()
    lag.start()
    t_start = time.time()
    cpu0 = time.process_time()
    deadline = time.monotonic() + cfg["duration"]

    async def client(n: int) -> None:
        http = Http(cfg["host"], cfg["port"], cfg["token"])
        bodies = [
            http.build("POST", "/api/v1/jobs", json.dumps({"source": s, "destination": d}).encode())
            for s, d in pairs
        ]
        k = n
        while time.monotonic() < deadline:
            t0 = time.perf_counter()
            try:
                status, _ = await http.send(bodies[k % len(bodies)], timeout=cfg["timeout"])
            except TimeoutError:
                status = -1
            except (OSError, ValueError):
                status = -2
                await asyncio.sleep(0.1)
            t1 = time.perf_counter()
            done_t.append(time.time() - t_start)
            latency.append((t1 - t0) * 1000)
            status_of.append(status)
            k += 1
        http.close()

    await asyncio.gather(*(client(n) for n in range(cfg["clients"])))
    wall = time.time() - t_start
    return {
        "t_start": t_start,
        "wall": wall,
        "done_t": done_t,
        "latency": latency,
        "status": status_of,
        "cpu_pct": 100 * (time.process_time() - cpu0) / wall,
        "lag": lag.stop(),
    }


class LoadProcess:
    """The REST load in a process of its own: started (imports done), then let go."""

    def __init__(self, cfg: dict[str, Any]) -> None:
        self.cfg = cfg
        ctx = mp.get_context("spawn")
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(target=load_main, args=(child, cfg), daemon=True)

    async def start(self) -> None:
        self.process.start()
        await asyncio.wait_for(asyncio.to_thread(self.conn.recv), 120)

    async def run(self) -> dict[str, Any]:
        self.conn.send("go")
        try:
            kind, detail = await asyncio.wait_for(
                asyncio.to_thread(self.conn.recv), self.cfg["duration"] + self.cfg["timeout"] + 120
            )
        finally:
            self.process.join(10)
            self.kill()
        if kind != "result":
            raise RuntimeError(f"load process: {detail}")
        return dict(detail)

    def kill(self) -> None:
        if self.process.is_alive():
            self.process.kill()


# ---------------------------------------------------------------- one scenario session


@dataclass
class Session:
    """What a session with robots does; every field has a neutral default."""

    robots: int
    window_s: float
    probe_jobs: int = 0  # dispatch probes, one at a time, spread over the window
    probe_gap_s: float = 0.05
    end_with_probes: bool = False  # the window is as long as the probes take
    job_rate: float = 0.0  # soak: jobs per second through the window (also timed)
    load: dict[str, Any] | None = None  # REST load; the window is its duration
    rss_every_s: float = 1.0
    warmup_s: float | None = None  # default --warmup


def register_robots(stack: BenchStack, count: int, prefix: str = "fb") -> list[tuple[str, str]]:
    ids = [f"{prefix}{i:04d}" for i in range(count)]
    stack.admin_token()
    # Few at a time: today's server deadlocks when 15+ requests hold pooled DB connections
    # while they wait for the hub (see the throughput scenario).
    with ThreadPoolExecutor(8) as pool:
        tokens = list(
            pool.map(lambda i: stack.add_robot(ids[i], Fleet.charger_of(i)), range(count))
        )
    return list(zip(ids, tokens, strict=True))


async def run_session(stack: BenchStack, args: argparse.Namespace, plan: Session) -> dict[str, Any]:
    robots = await asyncio.to_thread(register_robots, stack, plan.robots)
    health = stack.api("GET", "/health", auth=False)
    map_version = int(health.get("map_version") or 1)
    robot_compression = None if args.robot_compression == "none" else "deflate"
    events_compression = None if args.subscriber_compression == "none" else "deflate"
    server = ServerProcesses(stack.processes["server"].pid)
    out: dict[str, Any] = {"robots": plan.robots}
    observer = Observer(stack, [rid for rid, _ in robots], events_compression)
    fleet = Fleet(stack.robot_ws_url, robots, args.rate, map_version, robot_compression)
    loader = LoadProcess(plan.load) if plan.load else None
    lag = LagMonitor()
    lag.start()
    try:
        await observer.start()
        if loader:
            await loader.start()
        out["connected"], out["connect_s"] = await fleet.start(args.connect_timeout)
        await asyncio.sleep(args.warmup if plan.warmup_s is None else plan.warmup_s)
        rss: list[tuple[float, float]] = []
        rss_task = asyncio.create_task(_sample_rss(server, rss, plan.rss_every_s))
        cpu0, me0, w0 = server.cpu_seconds(), time.process_time(), time.time()
        wait0 = server.runqueue_wait_s()
        lag.lags.clear()
        work: list[Coroutine[Any, Any, Any]] = []
        probe: dict[str, Any] = {}
        if plan.probe_jobs or plan.job_rate:
            gap = plan.probe_gap_s
            if plan.job_rate:
                gap = 1.0 / plan.job_rate
            elif plan.probe_jobs > 1 and not plan.end_with_probes:
                gap = max(gap, plan.window_s / plan.probe_jobs)
            jobs = plan.probe_jobs or math.inf
            work.append(probe_dispatch(stack, fleet, jobs, gap, w0 + plan.window_s, probe))
        load: dict[str, Any] = {}
        if loader:

            async def _run_load() -> None:
                load.update(await loader.run())

            work.append(_run_load())
        elif not plan.end_with_probes:
            work.append(asyncio.sleep(plan.window_s))
        await asyncio.gather(*work)
        w1 = time.time()
        cpu1, me1 = server.cpu_seconds(), time.process_time()
        wait1 = server.runqueue_wait_s()
        out["connected_end"] = fleet.connected
        rss_task.cancel()
        rss.append((time.time(), server.rss_mb()))
        await asyncio.sleep(1.5)  # let the last states of the window arrive
        seen = await observer.stop()
    finally:
        await fleet.stop()
        observer.kill()
        if loader:
            loader.kill()
    out.update(
        window_s=w1 - w0,
        server_cpu_pct=100 * (cpu1 - cpu0) / (w1 - w0),
        server_wait_pct=100 * (wait1 - wait0) / (w1 - w0),
        load_average_end=os.getloadavg()[0],
        rss=[(t - w0, mb) for t, mb in rss],
        client_cpu_pct=100 * (me1 - me0) / (w1 - w0),
        client_lag=lag.stop(),
        observer_cpu_pct=seen["cpu_pct"],
        observer_lag=seen["lag"],
        subscriber={k: v for k, v in seen["stats"].items()},
        subscriber_closes=seen["closes"],
        snapshot_ms=seen["snapshot_ms"],
        reconnects=fleet.reconnects,
        skipped_rounds=fleet.skipped_rounds,
        unsent_backlog=fleet.unsent_backlog,
        problems=dict(fleet.problems),
        health=_health(seen["health"], w0, w1),
        telemetry=_telemetry(fleet, seen, w0, w1),
        target_rate=plan.robots * args.rate,
    )
    if probe:
        out["dispatch"] = probe
    if load:
        out["load"] = _load_figures(load, (plan.load or {})["duration"])
    return out


async def _sample_rss(
    server: ServerProcesses, into: list[tuple[float, float]], every: float
) -> None:
    while True:
        into.append((time.time(), await asyncio.to_thread(server.rss_mb)))
        await asyncio.sleep(every)


async def probe_dispatch(
    stack: BenchStack, fleet: Fleet, jobs: float, gap: float, until: float, out: dict[str, Any]
) -> None:
    """POST one job at a time; latency = the robot reading assign_job - the POST's start."""
    http = Http("127.0.0.1", stack.port, stack.admin_token())
    latencies: list[float] = []
    post_ms: list[float] = []
    failures: collections.Counter[str] = collections.Counter()
    n = 0
    while n < jobs and time.time() < until:
        source, destination = PROBE_PAIRS[n % len(PROBE_PAIRS)]
        request = http.build(
            "POST",
            "/api/v1/jobs",
            json.dumps({"source": source, "destination": destination}).encode(),
        )
        n += 1
        t0 = time.time()
        try:
            status, body = await http.send(request, timeout=10.0)
        except (OSError, TimeoutError, ValueError) as exc:
            failures[type(exc).__name__] += 1
            await asyncio.sleep(gap)
            continue
        post_ms.append((time.time() - t0) * 1000)
        if status != 201:
            failures[f"HTTP {status}"] += 1
            await asyncio.sleep(gap)
            continue
        job_id = int(json.loads(body)["id"])
        deadline = time.monotonic() + 10.0
        while job_id not in fleet.assigned and time.monotonic() < deadline:
            await asyncio.sleep(0.001)
        if job_id not in fleet.assigned:
            failures["not assigned within 10 s"] += 1
            continue
        latencies.append((fleet.assigned[job_id] - t0) * 1000)
        await asyncio.sleep(gap)  # the robot answers at once and is idle again
    http.close()
    out.update(summary_ms(latencies), post=summary_ms(post_ms), failures=dict(failures))


def _health(samples: list[tuple[float, float, int]], w0: float, w1: float) -> dict[str, Any]:
    """Percentiles of every sample answered in the window; a timeout counts as its 5 s."""
    inside = [(lat, status) for t, lat, status in samples if w0 <= t <= w1 + 1.5]
    return {**summary_ms([lat for lat, _ in inside]), "failed": sum(s != 200 for _, s in inside)}


def _telemetry(fleet: Fleet, seen: dict[str, Any], w0: float, w1: float) -> dict[str, Any]:
    """Match each arrival to its state: the newest send of that robot with that pose.x."""
    latencies, ingress, fanout = [], [], []
    per_second: dict[int, float] = {}  # worst latency of the states sent in each second
    delivered: set[int] = set()
    sends = [r.sends for r in fleet.robots]
    for index, k_mod, t_arrival, t_seen in zip(
        seen["robot"], seen["k"], seen["t"], seen["seen"], strict=True
    ):
        history = sends[index]
        newest = bisect.bisect_right(history, t_arrival) - 1
        if newest < 0:
            continue
        k = newest - (newest - k_mod) % POSE_STEPS
        if k < 0:
            continue
        t_sent = history[k]
        if not w0 <= t_sent <= w1:
            continue
        key = index * 10_000_000 + k
        if key in delivered:
            continue
        delivered.add(key)
        latencies.append((t_arrival - t_sent) * 1000)
        second = int(t_sent - w0)
        per_second[second] = max(per_second.get(second, 0.0), latencies[-1])
        if not math.isnan(t_seen) and t_sent - 0.5 <= t_seen <= t_arrival + 0.5:
            ingress.append((t_seen - t_sent) * 1000)
            fanout.append((t_arrival - t_seen) * 1000)
    sent = fleet.sent_between(w0, w1)
    return {
        "sent": sent,
        "sent_per_s": sent / (w1 - w0),
        "delivered": len(delivered),
        "delivered_fraction": len(delivered) / sent if sent else None,
        **summary_ms(latencies),
        "robot_to_server": summary_ms(ingress),
        "server_to_subscriber": summary_ms(fanout),
        "worst_per_second_ms": [round(per_second.get(i, 0.0), 1) for i in range(int(w1 - w0) + 1)],
    }


def _load_figures(load: dict[str, Any], duration: float) -> dict[str, Any]:
    """Jobs created per second over `duration` and per full 10 s window (by answer time)."""
    statuses = collections.Counter(load["status"])
    created = [t for t, s in zip(load["done_t"], load["status"], strict=True) if s == 201]
    in_time = [t for t in created if t <= duration]
    full = int(duration // 10)
    windows = [0] * full
    for t in in_time:
        if int(t // 10) < full:
            windows[int(t // 10)] += 1
    rates = [c / 10 for c in windows]
    names = {-1: "timeout", -2: "connection error"}
    return {
        "jobs_per_s": len(in_time) / duration,
        "window_rates": rates,
        "last_first": rates[-1] / rates[0] if len(rates) > 1 and rates[0] else None,
        "latency": summary_ms(list(load["latency"])),
        "answers": {names.get(s, f"HTTP {s}"): n for s, n in sorted(statuses.items())},
        "answered_late": len(created) - len(in_time),
        "client_cpu_pct": load["cpu_pct"],
        "client_lag": load["lag"],
    }


# ---------------------------------------------------------------- scenarios


def scenario_dispatch(stack: BenchStack, args: argparse.Namespace) -> dict[str, Any]:
    plan = Session(
        robots=3,
        window_s=args.dispatch_jobs * 2.0 + 30,  # a limit only: the probes end the window
        probe_jobs=args.dispatch_jobs,
        probe_gap_s=0.05,
        end_with_probes=True,
    )
    return run_async(run_session(stack, args, plan))


def scenario_telemetry(stack: BenchStack, args: argparse.Namespace) -> dict[str, Any]:
    plan = Session(robots=args.robots, window_s=args.duration, probe_jobs=args.dispatch_jobs)
    return run_async(run_session(stack, args, plan))


def scenario_throughput(stack: BenchStack, args: argparse.Namespace) -> dict[str, Any]:
    key = stack.api("POST", "/api-keys", {"name": "fleet-bench"})["key"]
    stations = stack.api("GET", "/stations")
    sources = [s["id"] for s in stations if s["kind"] in ("lab", "grasp")]
    targets = [s["id"] for s in stations if s["kind"] in ("lab", "place")]
    pairs = [(s, d) for s in sources for d in targets if s != d]
    random.Random(1).shuffle(pairs)
    load = {
        "host": "127.0.0.1",
        "port": stack.port,
        "token": key,
        "clients": args.clients,
        "duration": args.duration,
        "pairs": pairs,
        "timeout": 30.0,
    }
    plan = Session(robots=args.throughput_robots, window_s=args.duration, load=load)
    out = run_async(run_session(stack, args, plan))
    out["pairs"] = len(pairs)
    return out


def scenario_soak(stack: BenchStack, args: argparse.Namespace) -> dict[str, Any]:
    plan = Session(
        robots=args.soak_robots,
        window_s=args.soak_minutes * 60,
        job_rate=args.soak_job_rate,
        rss_every_s=10.0,
        warmup_s=args.soak_warmup,
    )
    out = run_async(run_session(stack, args, plan))
    samples = [mb for _, mb in out["rss"]]
    first = samples[0]
    out["soak"] = {
        "samples": len(samples),
        "first": first,
        "last": samples[-1],
        "min": min(samples),
        "max": max(samples),
        "flat": all(abs(mb - first) <= 0.10 * first for mb in samples),
        "growth_mb_per_min": (samples[-1] - first) / (out["window_s"] / 60),
    }
    return out


def _lab_stations() -> list[tuple[str, int]]:
    """(station id, floor) of the sample building's lab stations (read with the C loader)."""
    import yaml

    from maps.io import default_building_path

    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
    building = yaml.load(default_building_path().read_text(), Loader=loader)
    return [
        (s["id"], f["number"])
        for f in building["floors"]
        for s in f.get("stations", [])
        if s.get("kind", "lab") == "lab"
    ]


def _job_history(kind: str) -> list[tuple[str, int | None, str | None]]:
    """(event kind, robot event_seq, reason) of a seeded job that ended as `kind`."""
    if kind == "cancelled":
        return [("created", None, None), ("cancelled", None, "cancelled")]
    robot = [("accepted", 1, None), ("started", 2, None), ("finished", 3, None)]
    if kind == "failed":
        robot = [("accepted", 1, None), ("problem", 2, "arm_failure"), ("failed", 3, "arm_failure")]
    return [("created", None, None), ("assigned", None, None), *robot]


def seed_jobs(database_url: str, total: int) -> dict[str, Any]:
    """Write ended jobs with their events straight into the database, up to `total` jobs.

    SQLite rows go through the driver's executemany (values converted here the way the
    models store them); other databases through SQLAlchemy Core, with the id sequence
    moved past the ids written.
    """
    from sqlalchemy import func, insert, select, text

    from backend.db.migrate import upgrade_head
    from backend.db.models import JobEventRow, JobRow, RobotRow
    from backend.db.session import make_engine

    t0 = time.monotonic()
    upgrade_head(database_url)
    stations = _lab_stations()
    engine = make_engine(database_url)
    sqlite = engine.dialect.name == "sqlite"
    jobs_t, events_t, robots_t = JobRow.__table__, JobEventRow.__table__, RobotRow.__table__
    robot_ids = [f"seed{i:02d}" for i in range(10)]

    def write(db: Any, table: Any, rows: list[dict[str, Any]]) -> None:
        if not rows:
            return
        if not sqlite:
            db.execute(insert(table), rows)
            return
        columns = list(rows[0])
        pick = operator.itemgetter(*columns)
        # Stored as the models store them: naive UTC text (all times here are UTC) and JSON.
        times = [i for i, c in enumerate(columns) if isinstance(rows[0][c], datetime)]
        lists = [i for i, c in enumerate(columns) if isinstance(rows[0][c], list | dict)]
        values = []
        for row in rows:
            v = list(pick(row))
            for i in times:
                v[i] = v[i].replace(tzinfo=None).isoformat(" ", "microseconds")
            for i in lists:
                v[i] = json.dumps(v[i])
            values.append(tuple(v))
        db.exec_driver_sql(
            f"INSERT INTO {table.name} ({', '.join(columns)}) "
            f"VALUES ({', '.join('?' for _ in columns)})",
            values,
        )

    with engine.begin() as db:
        existing = db.scalar(select(func.count()).select_from(jobs_t)) or 0
        next_id = (db.scalar(select(func.max(jobs_t.c.id))) or 0) + 1
        have = set(db.scalars(select(robots_t.c.id).where(robots_t.c.id.in_(robot_ids))))
        write(
            db,
            robots_t,
            [
                {
                    "id": rid,
                    "name": rid,
                    "token_hash": hashlib.sha256(secrets.token_bytes(16)).hexdigest(),
                    "connected": False,
                    "status": "unknown",
                    "batteries": [],
                    "created_at": datetime.now(UTC),
                }
                for rid in robot_ids
                if rid not in have
            ],
        )
    need = max(0, total - existing)
    now = datetime.now(UTC)
    for start in range(0, need, 10_000):
        jobs, events = [], []
        for i in range(start, min(need, start + 10_000)):
            job_id = next_id + i
            source, source_floor = stations[i % len(stations)]
            dest, dest_floor = stations[(i * 7 + 3) % len(stations)]
            if dest == source:
                dest, dest_floor = stations[(i + 1) % len(stations)]
            created = now - timedelta(minutes=need - i)
            kind = "failed" if i % 50 == 0 else "cancelled" if i % 50 == 1 else "completed"
            robot_id = None if kind == "cancelled" else robot_ids[i % len(robot_ids)]
            jobs.append(
                {
                    "id": job_id,
                    "source": source,
                    "destination": dest,
                    "source_floor": source_floor,
                    "destination_floor": dest_floor,
                    "floors": list(dict.fromkeys([source_floor, dest_floor])),
                    "priority": 0,
                    "external_ref": f"LIMS-{job_id}",
                    "note": "",
                    "status": kind,
                    "robot_id": robot_id,
                    "map_version": 1,
                    "reason": {"failed": "arm_failure", "cancelled": "cancelled"}.get(kind),
                    "assign_acked": kind != "cancelled",
                    "cancel_requested": False,
                    "created_by": "seed",
                    "created_at": created,
                    "updated_at": created + timedelta(seconds=300),
                }
            )
            for seq, (event, robot_seq, reason) in enumerate(_job_history(kind), start=1):
                events.append(
                    {
                        "job_id": job_id,
                        "seq": seq,
                        "robot_event_seq": robot_seq,
                        "robot_id": robot_id,
                        "kind": event,
                        "phase": None,
                        "reason": reason,
                        "detail": "",
                        "ts": created + timedelta(seconds=60 * seq),
                    }
                )
        with engine.begin() as db:
            write(db, jobs_t, jobs)
            write(db, events_t, events)
    if need and engine.dialect.name == "postgresql":
        with engine.begin() as db:
            for table in ("jobs", "job_events"):
                db.execute(
                    text(
                        f"SELECT setval(pg_get_serial_sequence('{table}', 'id'), "
                        f"(SELECT max(id) FROM {table}))"
                    )
                )
    engine.dispose()
    return {"existing": existing, "inserted": need, "seconds": time.monotonic() - t0}


def scenario_jobs_page(stack: BenchStack, args: argparse.Namespace) -> dict[str, Any]:
    seeded = seed_jobs(stack.db_url, args.seed_jobs)
    stack.start_server()
    server = ServerProcesses(stack.processes["server"].pid)

    async def measure() -> dict[str, Any]:
        http = Http("127.0.0.1", stack.port, stack.admin_token())
        out: dict[str, Any] = {}
        for name, path in (
            ("all", "/api/v1/jobs?limit=100"),
            ("completed", "/api/v1/jobs?limit=100&status=completed"),
            ("failed", "/api/v1/jobs?limit=100&status=failed"),
        ):
            request = http.build("GET", path)
            times, statuses, sizes = [], collections.Counter(), []
            for n in range(args.page_requests + 2):
                t0 = time.perf_counter()
                status, body = await http.send(request, timeout=60)
                ms = (time.perf_counter() - t0) * 1000
                statuses[status] += 1
                if n == 0:
                    out[f"{name}_cold_ms"] = ms
                if n >= 2:  # two warm-ups
                    times.append(ms)
                    sizes.append(len(json.loads(body)) if status == 200 else 0)
            out[name] = {**summary_ms(times), "statuses": dict(statuses), "rows": max(sizes)}
        http.close()
        # The events snapshot reads the newest ended jobs too: time to its first frame.
        url = f"ws://127.0.0.1:{stack.port}/api/v1/events"
        snapshot_ms = []
        for _ in range(5):
            t0 = time.perf_counter()
            async with connect(
                url,
                additional_headers={"Authorization": f"Bearer {stack.admin_token()}"},
                max_size=None,
            ) as ws:
                await ws.recv()
            snapshot_ms.append((time.perf_counter() - t0) * 1000)
        out["snapshot"] = summary_ms(snapshot_ms)
        return out

    cpu0, t0 = server.cpu_seconds(), time.time()
    out = run_async(measure())
    out["server_cpu_pct"] = 100 * (server.cpu_seconds() - cpu0) / (time.time() - t0)
    out["rss"] = [(0.0, server.rss_mb())]
    out["seed"] = seeded
    return out


def cancel_leftover_jobs(database_url: str) -> int:
    """External database only: the queued jobs the throughput run left would feed later runs."""
    from sqlalchemy import text

    from backend.db.session import make_engine

    engine = make_engine(database_url)
    with engine.begin() as db:
        result = db.execute(
            text(
                "UPDATE jobs SET status = 'cancelled', reason = 'cancelled' "
                "WHERE status = 'queued' AND created_by = 'api-key:fleet-bench'"
            )
        )
    engine.dispose()
    return int(result.rowcount or 0)


RUNNERS: dict[str, Callable[[BenchStack, argparse.Namespace], dict[str, Any]]] = {
    "dispatch": scenario_dispatch,
    "telemetry": scenario_telemetry,
    "throughput": scenario_throughput,
    "jobs-page": scenario_jobs_page,
    "soak": scenario_soak,
}


# ---------------------------------------------------------------- report


def fmt(value: Any, unit: str = "", digits: int = 1) -> str:
    if value is None:
        return "—"
    if isinstance(value, float):
        return f"{value:,.{digits}f}{unit}"
    return f"{value:,}{unit}"


def verdict(ok: bool | None) -> str:
    return "—" if ok is None else "met" if ok else "NOT MET"


def report_rows(
    results: dict[str, Any], args: argparse.Namespace
) -> list[tuple[str, str, str, str]]:
    rows: list[tuple[str, str, str, str]] = []

    def add(figure: str, value: str, aim: str = "—", ok: bool | None = None) -> None:
        rows.append((figure, value, aim, verdict(ok)))

    def server_rows(name: str, r: dict[str, Any]) -> None:
        rss = [mb for _, mb in r.get("rss", [])]
        add(
            f"{name}: server CPU / RSS",
            f"{fmt(r.get('server_cpu_pct'), ' %')} of a core / "
            f"{fmt(rss[-1] if rss else None, ' MB')} (max {fmt(max(rss) if rss else None, ' MB')})",
        )
        if r.get("server_wait_pct") is not None:
            add(
                f"{name}: server waiting for a CPU, load avg at end",
                f"{fmt(r['server_wait_pct'], ' %')} of the time, {r['load_average_end']:.2f}",
            )
        if "health" in r:
            h = r["health"]
            add(
                f"{name}: /health p50 / p99 (every 100 ms; 5 s timeout)",
                f"{fmt(h['p50'], ' ms')} / {fmt(h['p99'], ' ms')} (max {fmt(h['max'], ' ms')}, "
                f"{h['failed']} failed)",
            )

    def client_rows(name: str, r: dict[str, Any]) -> None:
        lag, olag = r["client_lag"], r["observer_lag"]
        add(
            f"{name}: client CPU, robots / observer",
            f"{fmt(r['client_cpu_pct'], ' %')} (loop lag p99 {fmt(lag['p99'], ' ms')}) / "
            f"{fmt(r['observer_cpu_pct'], ' %')} (lag p99 {fmt(olag['p99'], ' ms')})",
        )

    def telemetry_rows(name: str, r: dict[str, Any], aim: bool) -> None:
        t = r["telemetry"]
        add(
            f"{name}: robots connected, states sent",
            f"{r['connected']:,} of {r['robots']:,} in {fmt(r['connect_s'], ' s')}, "
            f"{fmt(t['sent_per_s'], '/s', 0)} of "
            f"{fmt(float(r['target_rate']), '/s', 0)}, {r['reconnects']} reconnects"
            + (
                f", {r['unsent_backlog']:,} not sent (socket not drained)"
                if r["unsent_backlog"]
                else ""
            )
            + (
                f" ({r['connected_end']:,} at the end)"
                if r["connected_end"] != r["connected"]
                else ""
            ),
        )
        p99 = t["p99"]
        add(
            f"{name}: telemetry -> subscriber p50 / p99",
            f"{fmt(t['p50'], ' ms')} / {fmt(p99, ' ms')} (max {fmt(t['max'], ' ms')})",
            "p99 < 100 ms" if aim else "—",
            (p99 is not None and p99 < 100 and (t["delivered_fraction"] or 0) > 0) if aim else None,
        )
        add(
            f"{name}: delivered fraction of states",
            f"{fmt(100 * (t['delivered_fraction'] or 0), ' %')} "
            f"({t['delivered']:,} of {t['sent']:,})",
        )
        ing, fan = t["robot_to_server"], t["server_to_subscriber"]
        if ing["n"]:
            add(
                f"{name}: split by last_seen, robot->server / server->subscriber p99",
                f"{fmt(ing['p99'], ' ms')} / {fmt(fan['p99'], ' ms')}",
            )
        s = r["subscriber"]
        closes = collections.Counter(r["subscriber_closes"])
        add(
            f"{name}: subscriber frames",
            f"{fmt(s.get('frames', 0) / r['window_s'], '/s', 0)}, "
            f"{fmt(s.get('bytes', 0) / r['window_s'] / 1e6, ' MB/s', 2)}, "
            f"{s.get('snapshots', 0)} snapshots, {s.get('batched frames', 0)} batched, "
            f"{s.get('subscriber connects', 0)} connects"
            + (f"; ended: {dict(closes)}" if closes else ""),
        )

    def dispatch_row(name: str, d: dict[str, Any], aim: bool = True) -> None:
        fails = f", failures {d['failures']}" if d["failures"] else ""
        add(
            f"{name}: dispatch POST -> assign_job p50 / p99",
            f"{fmt(d['p50'], ' ms')} / {fmt(d['p99'], ' ms')} ({d['n']} jobs{fails})",
            "p99 < 20 ms" if aim else "—",
            (d["p99"] is not None and d["p99"] < 20 and not d["failures"]) if aim else None,
        )

    for name, r in results.items():
        if "error" in r:
            add(f"{name}: ERROR", r["error"].splitlines()[0][:90])
            continue
        if name == "dispatch":
            dispatch_row("3 robots", r["dispatch"])
            telemetry_rows("3 robots", r, aim=False)
            server_rows("3 robots", r)
            client_rows("3 robots", r)
        elif name == "telemetry":
            label = f"{r['robots']:,} robots"
            telemetry_rows(label, r, aim=True)
            dispatch_row(label, r["dispatch"])
            server_rows(label, r)
            client_rows(label, r)
        elif name == "throughput":
            ld = r["load"]
            label = f"REST {args.clients} clients"
            add(
                f"{label}: jobs created per s over {fmt(args.duration, ' s', 0)}",
                fmt(ld["jobs_per_s"], "/s"),
                ">= 500/s",
                ld["jobs_per_s"] >= 500,
            )
            add(
                f"{label}: per 10 s window",
                " ".join(f"{x:.0f}" for x in ld["window_rates"]),
            )
            ratio = ld["last_first"]
            add(
                f"{label}: last 10 s / first 10 s",
                fmt(ratio, "", 2),
                ">= 0.90",
                (ratio is not None and ratio >= 0.9) if len(ld["window_rates"]) > 1 else None,
            )
            lat = ld["latency"]
            add(
                f"{label}: POST latency p50 / p99",
                f"{fmt(lat['p50'], ' ms')} / {fmt(lat['p99'], ' ms')} "
                f"(max {fmt(lat['max'], ' ms')})",
            )
            add(f"{label}: answers", ", ".join(f"{k}: {v:,}" for k, v in ld["answers"].items()))
            add(
                f"{label}: load client CPU",
                f"{fmt(ld['client_cpu_pct'], ' %')} of a core (loop lag p99 "
                f"{fmt(ld['client_lag']['p99'], ' ms')})",
            )
            server_rows(label, r)
        elif name == "jobs-page":
            label = f"/jobs, {r['seed']['existing'] + r['seed']['inserted']:,} jobs"
            for key, query in (("all", "limit=100"), ("completed", "status=completed")):
                q = r[key]
                add(
                    f"{label}: GET ?{query} p50 / p99",
                    f"{fmt(q['p50'], ' ms')} / {fmt(q['p99'], ' ms')} ({q['n']} requests, "
                    f"{q['rows']} rows, cold {fmt(r[key + '_cold_ms'], ' ms')})",
                    "p99 < 50 ms",
                    q["p99"] is not None and q["p99"] < 50 and set(q["statuses"]) == {200},
                )
            q = r["failed"]
            add(
                f"{label}: GET ?status=failed p50 / p99",
                f"{fmt(q['p50'], ' ms')} / {fmt(q['p99'], ' ms')}",
            )
            add(
                f"{label}: events snapshot (connect -> first frame) p50",
                fmt(r["snapshot"]["p50"], " ms"),
            )
            server_rows(label, r)
        elif name == "soak":
            s = r["soak"]
            label = f"soak {r['robots']} robots {fmt(r['window_s'] / 60, ' min')}"
            add(
                f"{label}: RSS first / last / min / max",
                f"{s['first']:.0f} / {s['last']:.0f} / {s['min']:.0f} / {s['max']:.0f} MB "
                f"({s['samples']} samples, {s['growth_mb_per_min']:+.2f} MB/min)",
                "within ±10 % over 10 min",
                s["flat"] if r["window_s"] >= 599 else None,
            )
            telemetry_rows(label, r, aim=False)
            if "dispatch" in r:
                dispatch_row(label, r["dispatch"], aim=False)
            server_rows(label, r)
            client_rows(label, r)
    return rows


def print_report(
    results: dict[str, Any], args: argparse.Namespace, machine: str, notes: list[str]
) -> None:
    rows = report_rows(results, args)
    widths = [max(len(r[i]) for r in [*rows, ("figure", "value", "aim", "")]) for i in range(4)]
    line = "  ".join("-" * w for w in widths)
    print()
    print(machine)
    print(line)
    print(
        "  ".join(h.ljust(w) for h, w in zip(("figure", "value", "aim", ""), widths, strict=True))
    )
    print(line)
    for row in rows:
        print("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip())
    print(line)
    for note in notes:
        print(f"note: {note}")


def client_notes(results: dict[str, Any]) -> list[str]:
    notes = []
    for name, r in results.items():
        if "error" in r:
            continue
        for who, cpu in (
            ("robot process", r.get("client_cpu_pct")),
            ("observer", r.get("observer_cpu_pct")),
            ("load client", (r.get("load") or {}).get("client_cpu_pct")),
        ):
            if cpu is not None and cpu > 85:
                notes.append(
                    f"{name}: the {who} used {cpu:.0f} % of a core; the client may have been "
                    "the limit"
                )
        t = r.get("telemetry")
        if t and r.get("target_rate") and t["sent_per_s"] < 0.95 * r["target_rate"]:
            notes.append(
                f"{name}: robots sent {t['sent_per_s']:.0f}/s of {r['target_rate']:.0f}/s "
                f"({r['skipped_rounds']} rounds skipped): back-pressure or a slow client"
            )
        if r.get("problems"):
            notes.append(f"{name}: robot-side problems {r['problems']}")
    return notes


# ---------------------------------------------------------------- main


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument(
        "--scenarios",
        default=",".join(DEFAULT_SCENARIOS),
        help=f"comma-separated, any of {', '.join(SCENARIOS)}",
    )
    parser.add_argument("--robots", type=int, default=1000, help="robots in the telemetry run")
    parser.add_argument("--rate", type=float, default=10.0, help="state messages per robot per s")
    parser.add_argument(
        "--duration", type=float, default=60.0, help="seconds measured: telemetry and REST"
    )
    parser.add_argument("--warmup", type=float, default=3.0, help="seconds before measuring")
    parser.add_argument(
        "--connect-timeout",
        type=float,
        default=120.0,
        help="seconds for all robots to connect; the run goes on with those that did",
    )
    parser.add_argument(
        "--dispatch-jobs", type=int, default=100, help="dispatch probes per scenario"
    )
    parser.add_argument("--clients", type=int, default=64, help="concurrent REST clients")
    parser.add_argument(
        "--throughput-robots", type=int, default=0, help="robots connected during the REST run"
    )
    parser.add_argument("--seed-jobs", type=int, default=100_000, help="jobs for the /jobs page")
    parser.add_argument("--page-requests", type=int, default=50, help="timed GET /jobs per query")
    parser.add_argument("--soak", action="store_true", help="also run the RSS soak")
    parser.add_argument("--soak-minutes", type=float, default=10.0, help="soak length")
    parser.add_argument("--soak-robots", type=int, default=100, help="robots in the soak")
    parser.add_argument("--soak-job-rate", type=float, default=1.0, help="jobs per s in the soak")
    parser.add_argument(
        "--soak-warmup", type=float, default=30.0, help="seconds before the first RSS sample"
    )
    parser.add_argument(
        "--database-url",
        help="server database (e.g. postgresql+psycopg://...); default a fresh SQLite file "
        "per scenario. An external database keeps what the runs write.",
    )
    parser.add_argument("--live-view", action="store_true", help="run the viser live view")
    parser.add_argument(
        "--robot-compression",
        choices=("none", "deflate"),
        default="none",
        help="permessage-deflate on the robot sockets (the agent's default, but then every "
        "state goes through websockets' send, several times the client CPU)",
    )
    parser.add_argument(
        "--subscriber-compression",
        choices=("deflate", "none"),
        default="deflate",
        help="permessage-deflate on the events socket (what browsers negotiate)",
    )
    parser.add_argument(
        "--server-log-level",
        default="info",
        help="`labfleet serve --log-level` (info logs each request)",
    )
    parser.add_argument("--run-dir", type=Path, help="keep server logs and databases here")
    parser.add_argument("--json", type=Path, help="also write every figure to this JSON file")
    args = parser.parse_args(argv)
    wanted = [s.strip() for s in args.scenarios.split(",") if s.strip()]
    if args.soak and "soak" not in wanted:
        wanted.append("soak")
    unknown = [s for s in wanted if s not in SCENARIOS]
    if unknown:
        parser.error(f"unknown scenario {unknown[0]!r}; choose from {', '.join(SCENARIOS)}")
    args.scenario_list = wanted
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    load = os.getloadavg()
    database = (args.database_url or "sqlite").split(":")[0].split("+")[0]
    machine = (
        f"machine: {os.cpu_count()} cores, load average at start {load[0]:.2f} {load[1]:.2f} "
        f"{load[2]:.2f}; Python {sys.version.split()[0]}; database {database}; live view "
        f"{'on' if args.live_view else 'off'}; robot / events compression "
        f"{args.robot_compression} / {args.subscriber_compression}; "
        f"server log level {args.server_log_level}"
    )
    print(machine, flush=True)
    base = args.run_dir or Path(tempfile.mkdtemp(prefix="fleet-scale-"))
    results: dict[str, Any] = {}
    failed = False
    for name in args.scenario_list:
        print(f"== {name}", flush=True)
        run_dir = base / name
        if run_dir.exists() and not args.database_url:
            shutil.rmtree(run_dir)
        t0 = time.monotonic()
        try:
            with BenchStack(
                run_dir,
                database_url=args.database_url,
                live_view=args.live_view,
                log_level=args.server_log_level,
            ) as stack:
                if name != "jobs-page":  # it writes its database before the server starts
                    stack.start_server()
                results[name] = RUNNERS[name](stack, args)
            if name == "throughput" and args.database_url:
                cancelled = cancel_leftover_jobs(args.database_url)
                print(f"   cancelled {cancelled} queued benchmark jobs in the database")
        except Exception as exc:
            failed = True
            results[name] = {"error": f"{type(exc).__name__}: {exc}"}
            traceback.print_exc()
            print(f"   server log: {run_dir / 'server.log'}", file=sys.stderr)
        print(f"   {time.monotonic() - t0:.0f} s", flush=True)
    print_report(results, args, machine, client_notes(results))
    if args.json:
        args.json.write_text(json.dumps({"machine": machine, "results": results}, indent=1))
    if not args.run_dir:
        shutil.rmtree(base, ignore_errors=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
