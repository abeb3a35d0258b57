"""Robot sockets served by a gateway process (`LABFLEET_ROBOT_GATEWAY_PROCESSES=1`): a real
`labfleet serve` hands each robot connection to its gateway; robots keep the one URL.

What the in-process route promises, the gateway keeps: the robot's state reaches the
robots list and the events stream, bad tokens and hellos are refused with the same codes,
malformed and oversized messages get the same answers, and a gateway that dies is started
again while its robots reconnect.
"""

from __future__ import annotations

import asyncio
import json
import os
import signal
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import ConnectionClosed, InvalidStatus

from labfleet_cli.stack import Stack
from robot_agent import protocol as p
from tests.databases import sqlite_url

# Test robots speak only when the test says so: no heartbeat timeouts meanwhile.
GATEWAY_ON = {"LABFLEET_ROBOT_GATEWAY_PROCESSES": "1", "LABFLEET_ROBOT_HEARTBEAT_TIMEOUT_S": "120"}


@pytest.fixture
def gateway_stack(tmp_path: Path) -> Iterator[Stack]:
    run_dir = tmp_path / "run"
    with Stack(run_dir, database_url=sqlite_url(run_dir), env=GATEWAY_ON) as stack:
        stack.start_server()
        yield stack


def gateway_pids(stack: Stack) -> list[int]:
    server = stack.processes["server"].pid
    children = Path(f"/proc/{server}/task/{server}/children").read_text().split()
    return [int(pid) for pid in children if b"backend.gateway" in cmdline(int(pid))]


def cmdline(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


async def robot_socket(stack: Stack, token: str | None, **headers: str) -> ClientConnection:
    if token is not None:
        headers["Authorization"] = f"Bearer {token}"
    return await connect(stack.robot_ws_url, additional_headers=headers, max_size=None)


async def received(ws: ClientConnection, kind: type[p.Message], timeout: float = 20) -> Any:
    async with asyncio.timeout(timeout):
        while True:
            message = p.parse_to_agent(await ws.recv())
            if isinstance(message, kind):
                return message


async def closed_with(ws: ClientConnection, timeout: float = 20) -> int | None:
    async with asyncio.timeout(timeout):
        with pytest.raises(ConnectionClosed):
            while True:
                await ws.recv()
    return ws.close_code


async def say_hello(stack: Stack, robot_id: str) -> ClientConnection:
    ws = await robot_socket(stack, stack.robot_tokens[robot_id])
    await ws.send(p.dump(p.Hello(seq=1, robot_id=robot_id)))
    await received(ws, p.Welcome)
    return ws


def state(seq: int, x: float) -> str:
    pose = p.Pose(x=x, y=5.0, theta=90.0, floor=2)
    return p.dump(p.State(seq=seq, status="idle", pose=pose, charger="ch_2a"))


def poll(stack: Stack, predicate: Any, timeout: float = 20) -> Any:
    return stack.wait_for(predicate, timeout=timeout, interval=0.1)


def pose_x(stack: Stack, robot_id: str) -> float | None:
    return (stack.api("GET", f"/robots/{robot_id}")["pose"] or {}).get("x")


def test_states_reach_the_robots_list_and_the_events_stream(gateway_stack: Stack) -> None:
    stack = gateway_stack
    stack.add_robot("1A", "ch_2a")
    assert len(gateway_pids(stack)) == 1

    async def run() -> None:
        events = await connect(
            stack.base_url.replace("http", "ws") + "/api/v1/events",
            additional_headers={"Authorization": f"Bearer {stack.admin_token()}"},
        )
        ws = await say_hello(stack, "1A")
        await received(ws, p.MapUpdate)
        assert stack.health()["robot_gateway_sessions"] == 1
        for seq in range(2, 12):  # a robot at 10 Hz; the newest state wins
            await ws.send(state(seq, 12.0 + seq / 100))
            await asyncio.sleep(0.1)
        seen = None
        async with asyncio.timeout(20):
            while seen != 12.11:
                frame = json.loads(await events.recv())
                items = frame.get("events", [frame])
                for robot in [e["robot"] for e in items if e.get("type") == "robot"]:
                    seen = (robot["pose"] or {}).get("x") if robot["id"] == "1A" else seen
        robot = stack.api("GET", "/robots/1A")
        assert robot["connected"] and robot["status"] == "idle" and robot["pose"]["x"] == 12.11
        assert robot["ip"] == "127.0.0.1"
        await ws.close()
        await events.close()

    asyncio.run(run())
    poll(stack, lambda: not stack.api("GET", "/robots/1A")["connected"])
    assert stack.health()["robot_gateway_sessions"] == 0


def test_hostile_robot_sockets_get_what_the_route_gives(gateway_stack: Stack) -> None:
    stack = gateway_stack
    stack.add_robot("1A", "ch_2a")
    stack.add_robot("2B", "ch_2b")

    async def run() -> None:
        good = await say_hello(stack, "1A")
        for token in (None, "lfr_1A_not-the-token"):
            ws = await robot_socket(stack, token)
            assert await closed_with(ws) == 4401
        # A's token speaking as B; a first message that is no hello; no JSON at all
        for first, code in [
            (p.dump(p.Hello(seq=1, robot_id="2B")), "wrong_robot"),
            (state(1, 12.0), "hello_expected"),
            ("{not json", "bad_json"),
        ]:
            ws = await robot_socket(stack, stack.robot_tokens["1A"])
            await ws.send(first)
            assert (await received(ws, p.ErrorReply)).code == code
            assert await closed_with(ws) == 4403
        with pytest.raises(InvalidStatus) as refused:
            await robot_socket(stack, stack.robot_tokens["2B"], Origin="https://evil.example")
        assert refused.value.response.status_code == 403

        # On an open session: each bad message is answered, and the session stays.
        for raw, code in [
            ("{}", "invalid"),
            ('{"type":"state","seq":5,"status":"idle","pose":{"x":NaN}}', "invalid"),
            ("x" * (p.MAX_MESSAGE_BYTES + 1), "too_large"),
        ]:
            await good.send(raw)
            assert (await received(good, p.ErrorReply)).code == code
        await good.send(p.dump(p.MapAck(seq=9, map_version=1)))
        await good.send("[]")
        assert (await received(good, p.ErrorReply)).code == "bad_message"

        flood = await say_hello(stack, "2B")
        for seq in range(400):  # over 200 non-state messages a second
            await flood.send(p.dump(p.MapAck(seq=seq + 2, map_version=1)))
        assert (await received(flood, p.ErrorReply)).code == "rate_limited"
        await flood.send(b"y" * (5 * 1024 * 1024))  # larger than any frame the server reads
        assert await closed_with(flood) == 1009

        await good.send(state(10, 13.0))
        poll(stack, lambda: pose_x(stack, "1A") == 13.0)
        assert stack.api("GET", "/robots/1A")["connected"]
        await good.close()

    asyncio.run(run())
    assert stack.health()["status"] == "ok"


def test_a_killed_gateway_comes_back_and_its_robots_reconnect_until_revoked(
    gateway_stack: Stack,
) -> None:
    stack = gateway_stack
    stack.add_robot("1A", "ch_2a")

    async def run() -> None:
        ws = await say_hello(stack, "1A")
        [gateway] = gateway_pids(stack)
        os.kill(gateway, signal.SIGKILL)
        await closed_with(ws)
        poll(stack, lambda: not stack.api("GET", "/robots/1A")["connected"])
        alerts = stack.api("GET", "/alerts")
        assert any(a["kind"] == "robot_offline" and a["robot_id"] == "1A" for a in alerts)
        restarted = poll(stack, lambda: [pid for pid in gateway_pids(stack) if pid != gateway])
        assert len(restarted) == 1
        ws = await say_hello(stack, "1A")
        await ws.send(state(2, 14.0))
        poll(stack, lambda: pose_x(stack, "1A") == 14.0)
        stack.add_robot("1A", "ch_2a")  # its token rotated: the old one speaks no more
        assert await closed_with(ws) == 4401

    asyncio.run(run())
