"""VDA 5050 master control under load: N vehicles publishing state at 1 Hz (issue 22).

Runs the real server (its master control on the real Mosquitto at 127.0.0.1:1883) with N
registered VDA 5050 vehicles. The vehicles are MQTT clients in this process (one
connection each, `connection` ONLINE with a last will, then a schema-valid `state` every
second, staggered), whose pose encodes the state's headerId; a browser-like subscriber on
the events websocket decodes each robot event's pose and measures state-to-browser latency
(MQTT publish -> bridge -> hub -> events frame). Server CPU is utime+stime of the server
process from /proc over the window, minus the same window with the vehicles silent.

    .venv/bin/python benchmarks/vda5050.py --vehicles 10,50 --seconds 30
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import tempfile
import time
import uuid
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import aiomqtt
from websockets.asyncio.client import connect

from labfleet_cli.stack import Stack

BROKER = ("127.0.0.1", 1883)
MANUFACTURER = "Bench"
REFERENCE_X = 10.0  # floor 2 of the sample building
SLOTS = 400  # headerId modulo this is encoded in the pose's x (1 cm apart)


def cpu_seconds(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def state(serial: str, index: int, header_id: int) -> dict[str, Any]:
    return {
        "headerId": header_id,
        "timestamp": datetime.now(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z"),
        "version": "2.1.0",
        "manufacturer": MANUFACTURER,
        "serialNumber": serial,
        "orderId": "",
        "orderUpdateId": 0,
        "lastNodeId": "",
        "lastNodeSequenceId": 0,
        "driving": False,
        "operatingMode": "AUTOMATIC",
        "nodeStates": [],
        "edgeStates": [],
        "agvPosition": {
            "x": 1.0 + (header_id % SLOTS) * 0.01,
            "y": 0.5 + index * 0.05,
            "theta": 0.0,
            "mapId": "2",
            "positionInitialized": True,
        },
        "actionStates": [],
        "batteryState": {"batteryCharge": 80.0, "charging": False},
        "errors": [],
        "safetyState": {"eStop": "NONE", "fieldViolation": False},
    }


class Run:
    def __init__(self, interface: str, serials: list[str]) -> None:
        self.interface = interface
        self.serials = serials
        self.sent: dict[str, dict[int, float]] = {s: {} for s in serials}
        self.latencies: list[float] = []
        self.published = 0
        self.measuring = False
        self.publishing = asyncio.Event()

    def topic(self, serial: str, kind: str) -> str:
        return f"{self.interface}/v2/{MANUFACTURER}/{serial}/{kind}"

    async def vehicle(self, index: int, serial: str) -> None:
        header = {"connection": 0, "state": 0}

        def connection(state_: str) -> str:
            header["connection"] += 1
            return json.dumps(
                {
                    "headerId": header["connection"],
                    "timestamp": datetime.now(UTC).isoformat().replace("+00:00", "Z"),
                    "version": "2.1.0",
                    "manufacturer": MANUFACTURER,
                    "serialNumber": serial,
                    "connectionState": state_,
                }
            )

        will = aiomqtt.Will(self.topic(serial, "connection"), connection("CONNECTIONBROKEN"), 1)
        async with aiomqtt.Client(
            *BROKER, identifier=f"bench-{serial}-{uuid.uuid4().hex[:6]}", will=will
        ) as client:
            await client.publish(self.topic(serial, "connection"), connection("ONLINE"), qos=1)
            await self.publishing.wait()
            await asyncio.sleep(index / len(self.serials))  # staggered over the second
            loop = asyncio.get_running_loop()
            due = loop.time()
            while True:
                header["state"] += 1
                body = json.dumps(state(serial, index, header["state"]))
                self.sent[serial][header["state"] % SLOTS] = time.monotonic()
                await client.publish(self.topic(serial, "state"), body, qos=0)
                self.published += self.measuring
                due += 1.0
                await asyncio.sleep(max(0.0, due - loop.time()))

    async def subscriber(self, url: str, token: str, ready: asyncio.Event) -> None:
        async with connect(
            url, additional_headers={"Authorization": f"Bearer {token}"}, max_size=None
        ) as ws:
            async for raw in ws:
                now = time.monotonic()
                frame = json.loads(raw)
                kind = frame.get("type")
                if kind == "snapshot":
                    ready.set()
                    continue
                items = frame.get("events", []) if kind == "events" else [frame]
                for item in items:
                    robot = item.get("robot") if item.get("type") == "robot" else None
                    if not robot or not robot.get("pose") or robot["id"] not in self.sent:
                        continue
                    slot = round((robot["pose"]["x"] - REFERENCE_X - 1.0) / 0.01) % SLOTS
                    sent = self.sent[robot["id"]].get(slot)
                    if sent is not None and self.measuring:
                        self.latencies.append((now - sent) * 1000)


async def measure(stack: Stack, run: Run, seconds: float, warmup: float) -> dict[str, Any]:
    pid = stack.processes["server"].pid
    ready = asyncio.Event()
    token = stack.admin_token()
    url = f"ws://127.0.0.1:{stack.port}/api/v1/events"
    tasks = [asyncio.create_task(run.subscriber(url, token, ready))]
    tasks += [asyncio.create_task(run.vehicle(i, s)) for i, s in enumerate(run.serials)]
    await asyncio.wait_for(ready.wait(), 30)
    await asyncio.sleep(2.0)
    idle0 = cpu_seconds(pid)
    await asyncio.sleep(seconds)
    idle_cpu = (cpu_seconds(pid) - idle0) / seconds
    run.publishing.set()
    await asyncio.sleep(warmup)
    run.measuring = True
    t0, c0 = time.monotonic(), cpu_seconds(pid)
    await asyncio.sleep(seconds)
    elapsed = time.monotonic() - t0
    busy_cpu = (cpu_seconds(pid) - c0) / elapsed
    run.measuring = False
    for task in tasks:
        task.cancel()
    await asyncio.gather(*tasks, return_exceptions=True)
    lat = sorted(run.latencies)
    status = await asyncio.to_thread(stack.api, "GET", "/vda5050")
    return {
        "vehicles": len(run.serials),
        "states/s": round(run.published / elapsed, 1),
        "server CPU idle %": round(idle_cpu * 100, 1),
        "server CPU %": round(busy_cpu * 100, 1),
        "bridge CPU % (difference)": round((busy_cpu - idle_cpu) * 100, 1),
        "latency samples": len(lat),
        "latency p50 ms": round(statistics.median(lat), 1) if lat else None,
        "latency p99 ms": round(lat[int(len(lat) * 0.99) - 1], 1) if lat else None,
        "latency max ms": round(lat[-1], 1) if lat else None,
        "invalid": status["invalid"],
    }


def one(count: int, seconds: float, warmup: float) -> dict[str, Any]:
    interface = f"bench{uuid.uuid4().hex[:8]}"
    serials = [f"B{i:03d}" for i in range(count)]
    with tempfile.TemporaryDirectory() as tmp, Stack(Path(tmp) / "run") as stack:
        stack.env.update(
            {
                "LABFLEET_VDA5050_BROKER_URL": f"mqtt://{BROKER[0]}:{BROKER[1]}",
                "LABFLEET_VDA5050_INTERFACE": interface,
                "LABFLEET_LIVE_VIEW_ENABLED": "false",
            }
        )
        stack.start_server()
        for serial in serials:
            stack.api(
                "POST",
                "/robots",
                {
                    "id": serial,
                    "vda5050": {"manufacturer": MANUFACTURER, "serial_number": serial},
                },
            )
        return asyncio.run(measure(stack, Run(interface, serials), seconds, warmup))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", default="10,50", help="vehicle counts, comma-separated")
    parser.add_argument("--seconds", type=float, default=30.0, help="measured window")
    parser.add_argument("--warmup", type=float, default=5.0)
    args = parser.parse_args()
    for count in (int(n) for n in args.vehicles.split(",")):
        print(json.dumps(one(count, args.seconds, args.warmup)), flush=True)


if __name__ == "__main__":
    main()
