"""A VDA 5050 vehicle beside LabFleet robots (issue 22), on the real processes and the real
broker: the server's master control, `labfleet sim --vda5050` and LabFleet agents. Each
test has its own interface name, so parallel runs never cross topics."""

from __future__ import annotations

import asyncio
import json
import math
import re
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from backend.vda5050 import schemas
from labfleet_cli.stack import Stack
from maps.index import BuildingIndex
from maps.io import default_building_path, load_building
from robot_agent.rmc import LineConnection
from tests.integration.conftest import job_done, robots_ready
from tests.integration.test_multifloor import DOWN, UP, max_occupants
from tests.mqtt import BROKER_URL, Recorder, publish, unique_interface

SINGLE_FLOOR = {"source": "st_sample_prep", "destination": "st_centrifuge"}  # through door D2
OTHER_SINGLE_FLOOR = {"source": "st_liquid_handler", "destination": "st_incubator"}
FAR_ON_FLOOR_2 = {"source": "st_storage", "destination": "st_sample_prep"}
ROBOTS = ["1A", "V1"]
BUILDING = BuildingIndex(load_building(default_building_path()))


@dataclass
class Fleet:
    stack: Stack
    recorder: Recorder
    interface: str
    injected: set[bytes]

    def topic(self, serial: str, kind: str) -> str:
        return f"{self.interface}/v2/SimVendor/{serial}/{kind}"

    def control(self, line: str) -> str:
        """A line to the simulated vehicle's control port (FAIL, DROP, RECONNECT)."""

        async def ask() -> str:
            connection = LineConnection()
            await connection.connect("127.0.0.1", self.stack.sim_vehicles["V1"]["control_port"])
            try:
                return await connection.request(line)
            finally:
                await connection.close()

        return asyncio.run(ask())

    def inject(self, serial: str, kind: str, payload: bytes) -> None:
        self.injected.add(payload)
        publish(self.topic(serial, kind), payload)


@pytest.fixture
def fleet(stack: Stack) -> Iterator[Fleet]:
    """1A (LabFleet agent, 60 %) and V1 (simulated VDA 5050 vehicle, 90 %), both idle."""
    interface = unique_interface()
    with Recorder(f"{interface}/#") as recorder:
        stack.env.update(
            {
                "LABFLEET_VDA5050_BROKER_URL": BROKER_URL,
                "LABFLEET_VDA5050_INTERFACE": interface,
                "LABFLEET_ROBOT_DISCONNECT_TIMEOUT_S": "3",
            }
        )
        stack.start_sim(
            ["1A"],
            speed=25,
            batteries=[60],
            extra=[
                "--vda5050",
                "V1",
                "--vda5050-interface",
                interface,
                "--vda5050-batteries",
                "90",
            ],
        )
        stack.env.update(stack.controllers_env())
        stack.start_server()
        stack.add_vda5050_vehicle("V1")
        stack.start_agent("1A")
        stack.wait_for(lambda: robots_ready(stack, ROBOTS), timeout=60)
        yield Fleet(stack, recorder, interface, set())


def assert_every_message_validates(recorder: Recorder, injected: set[bytes]) -> None:
    """Each message on the prefix follows the 2.1.0 schema of its topic — the bridge's
    orders and instant actions above all (the test's own bad messages aside)."""
    published = 0
    for message in recorder.messages:
        if message.payload in injected or message.payload == b"":
            continue
        kind = message.topic.rsplit("/", 1)[1]
        body = json.loads(message.payload)
        problem = schemas.problem(kind, body)  # type: ignore[arg-type]
        assert problem is None, f"{message.topic}: {problem}"
        published += kind in ("order", "instantActions")
    assert published > 0


def orders_of(fleet: Fleet, order_id: str) -> list[dict]:
    bodies = [json.loads(m.payload) for m in fleet.recorder.on("/V1/order")]
    return [b for b in bodies if b["orderId"] == order_id]


def instant_actions(fleet: Fleet) -> list[str]:
    return [
        a["actionType"]
        for m in fleet.recorder.on("/V1/instantActions")
        for a in json.loads(m.payload)["actions"]
    ]


def events(job: dict, kind: str | None = None) -> list[dict]:
    return [e for e in job["events"] if kind is None or e["kind"] == kind]


def on_charger(stack: Stack, robot_id: str) -> bool:
    """Idle or charging on its home charger, with nothing on board."""
    robot = stack.api("GET", f"/robots/{robot_id}")
    charger = BUILDING.station_node(robot["charger"])
    pose = robot["pose"]
    return (
        robot["status"] in ("idle", "charging")
        and robot["current_job"] is None
        and robot["payload"] is None
        and charger is not None
        and pose is not None
        and pose["floor"] == charger.floor
        and math.dist((pose["x"], pose["y"]), (charger.x, charger.y)) < 0.1
    )


def test_mixed_fleet_by_battery_single_floor_and_multifloor_with_both_riding(
    fleet: Fleet,
) -> None:
    stack = fleet.stack
    first = stack.api("POST", "/jobs", SINGLE_FLOOR)
    assigned = stack.wait_for(
        lambda: (j := stack.api("GET", f"/jobs/{first['id']}"))["robot_id"] and j, timeout=30
    )
    assert assigned["robot_id"] == "V1"  # 90 % beats 60 %
    second = stack.api("POST", "/jobs", OTHER_SINGLE_FLOOR)
    done = [
        stack.wait_for(lambda j=j: job_done(stack, j["id"]), timeout=120) for j in (first, second)
    ]
    assert [d["status"] for d in done] == ["completed", "completed"], [d["reason"] for d in done]
    assert [d["robot_id"] for d in done] == ["V1", "1A"]

    vda_job = done[0]
    phases = [e["phase"] for e in events(vda_job, "phase")]
    assert phases[:4] == ["to_source", "grasping", "to_destination", "placing"]
    assert [e["kind"] for e in vda_job["events"]][-2:] == ["finished", "phase"]
    # One order, released gate by gate: the horizon first, then updates 1, 2, ... that
    # release the door's edge (D2 between f2_k2 and f2_k3) once its controller says open.
    orders = orders_of(fleet, f"job-{first['id']}")
    assert [o["orderUpdateId"] for o in orders] == list(range(len(orders)))
    assert len(orders) >= 3
    assert any(not n["released"] for n in orders[0]["nodes"])
    door = {"f2_k2-f2_k3", "f2_k3-f2_k2"}
    released_in = [
        o["orderUpdateId"]
        for o in orders
        for e in o["edges"]
        if e["edgeId"] in door and e["released"]
    ]
    assert released_in and min(released_in) > 0, "the door's edge was horizon at first"
    pick = [
        a for o in orders for n in o["nodes"] for a in n["actions"] if a["actionType"] == "pick"
    ]
    assert pick and {"key": "stationName", "value": "st_sample_prep"} in pick[0]["actionParameters"]
    for node in orders[0]["nodes"]:
        assert node["nodePosition"]["mapId"] == "2"
    stack.wait_for(lambda: all(on_charger(stack, r) for r in ROBOTS), timeout=60)

    # Multifloor: V1 up (the higher battery takes the first job), 1A down, at once.
    up = stack.api("POST", "/jobs", UP)
    stack.wait_for(lambda: stack.api("GET", f"/jobs/{up['id']}")["robot_id"] == "V1", timeout=30)
    down = stack.api("POST", "/jobs", DOWN)
    holders: set[str] = set()

    def both_done() -> list[dict] | None:
        holders.update(e["holder"] for e in stack.api("GET", "/elevators") if e["holder"])
        ended = [job_done(stack, j["id"]) for j in (up, down)]
        return ended if all(ended) else None

    ended = stack.wait_for(both_done, timeout=300, interval=0.05)
    assert [d["status"] for d in ended] == ["completed", "completed"], [d["reason"] for d in ended]
    assert [d["robot_id"] for d in ended] == ["V1", "1A"]
    assert holders == {"V1", "1A"}, "each held the elevator lease"
    up_phases = [e["phase"] for e in events(ended[0], "phase")]
    assert "elevator_entry" in up_phases and "elevator_ride" in up_phases
    assert up_phases.index("elevator_ride") < up_phases.index("placing")
    assert max_occupants(stack) == 1, "two robots were in the car at once"
    assert all(e["holder"] is None for e in stack.api("GET", "/elevators"))
    up_orders = orders_of(fleet, f"job-{up['id']}")
    maps = [n["nodePosition"]["mapId"] for n in up_orders[0]["nodes"]]
    assert "2" in maps and "3" in maps  # the ride's edge joins the floors' lift nodes

    # A cancel while the vehicle is in the car waits until it is out (never stop in a car).
    stack.wait_for(lambda: all(on_charger(stack, r) for r in ROBOTS), timeout=60)
    job = stack.api("POST", "/jobs", UP)
    stack.wait_for(
        lambda: stack.api("GET", f"/jobs/{job['id']}")["phase"] == "elevator_entry",
        timeout=60,
        interval=0.02,
    )
    asked = time.monotonic()
    stack.api("POST", f"/jobs/{job['id']}/cancel")
    cancelled = stack.wait_for(lambda: job_done(stack, job["id"]), timeout=60)
    assert cancelled["status"] == "cancelled"
    assert "elevator_ride" in [e["phase"] for e in events(cancelled, "phase")]
    out = next(  # the vehicle out of the car on floor 3, in this job's order
        m.at
        for m in fleet.recorder.on("/V1/state")
        if (state := json.loads(m.payload))["orderId"] == f"job-{job['id']}"
        and state["lastNodeId"] == "f3_lift"
    )
    assert asked < out, "the cancel came after the vehicle had left the car"
    cancel = next(
        m.at
        for m in fleet.recorder.on("/V1/instantActions")
        if m.at > asked
        and any(a["actionType"] == "cancelOrder" for a in json.loads(m.payload)["actions"])
    )
    assert cancel > out, "cancelOrder went out before the vehicle had left the car"
    stack.wait_for(lambda: on_charger(stack, "V1"), timeout=60)  # home again, by the car
    assert max_occupants(stack) == 1
    assert all(e["holder"] is None for e in stack.api("GET", "/elevators"))

    robot = stack.api("GET", "/robots/V1")
    assert robot["kind"] == "vda5050"
    assert robot["vda5050"]["serial_number"] == "V1"
    assert robot["factsheet"]["typeSpecification"]["agvKinematic"] == "DIFF"
    assert stack.api("GET", "/vda5050")["invalid"].get("schema", 0) == 0
    assert_every_message_validates(fleet.recorder, fleet.injected)


def test_pause_cancel_bad_input_and_last_will(fleet: Fleet, tmp_path: Path) -> None:
    stack = fleet.stack
    # Pause on the way to the source, cancel, resume: cancelOrder, and the job is cancelled
    # at the next node (a safe point), from where the vehicle drives home.
    job = stack.api("POST", "/jobs", FAR_ON_FLOOR_2)
    stack.wait_for(
        lambda: stack.api("GET", f"/jobs/{job['id']}")["phase"] == "to_source", timeout=30
    )
    stack.api("POST", "/vda5050/vehicles/V1/pause", {"paused": True})
    stack.api("POST", f"/jobs/{job['id']}/cancel")
    stack.wait_for(lambda: "cancelOrder" in instant_actions(fleet), timeout=30)
    stack.api("POST", "/vda5050/vehicles/V1/pause", {"paused": False})
    cancelled = stack.wait_for(lambda: job_done(stack, job["id"]), timeout=60)
    assert cancelled["status"] == "cancelled"
    actions = instant_actions(fleet)
    assert actions.index("startPause") < actions.index("cancelOrder") < actions.index("stopPause")
    assert "grasping" not in [e["phase"] for e in cancelled["events"]]
    stack.wait_for(lambda: on_charger(stack, "V1"), timeout=60)

    # Bad input while both robots run jobs: counted, logged, ignored.
    last_state = json.loads(fleet.recorder.on("/V1/state")[-1].payload)
    stale = json.dumps({**last_state, "headerId": 0}).encode()
    no_battery = {k: v for k, v in last_state.items() if k != "batteryState"}
    ghost = {**last_state, "serialNumber": "GHOST"}
    jobs = [
        stack.api("POST", "/jobs", SINGLE_FLOOR),
        stack.api("POST", "/jobs", OTHER_SINGLE_FLOOR),
    ]
    fleet.inject("V1", "state", b'{"headerId": 1, "this is": not JSON')
    fleet.inject("V1", "state", json.dumps({**no_battery, "headerId": 10**9}).encode())
    fleet.inject("GHOST", "state", json.dumps(ghost).encode())
    fleet.inject("V1", "state", stale)
    fleet.inject("V1", "state", b'{"pad": "' + b"x" * 1_000_000 + b'"}')

    def counted() -> dict | None:
        status = stack.api("GET", "/vda5050")
        want = {"bad_json", "schema", "unknown_vehicle", "out_of_order", "too_large"}
        return status if want <= set(status["invalid"]) else None

    status = stack.wait_for(counted, timeout=30)
    v1 = next(v for v in status["vehicles"] if v["robot_id"] == "V1")
    assert {"bad_json", "schema", "out_of_order", "too_large"} <= set(v1["invalid"])
    assert "SimVendor/GHOST" in status["unknown_vehicles"]
    done = [stack.wait_for(lambda j=j: job_done(stack, j["id"]), timeout=120) for j in jobs]
    assert [d["status"] for d in done] == ["completed", "completed"]
    assert {d["robot_id"] for d in done} == {"V1", "1A"}
    log = (stack.run_dir / "server.log").read_text()
    assert re.search(r"robot V1.*schema: not a valid state: \$: 'batteryState'", log), log[-2000:]
    assert "robot V1" in log and "out_of_order" in log and "too_large" in log
    stack.wait_for(lambda: all(on_charger(stack, r) for r in ROBOTS), timeout=60)

    # A pick that fails: the job fails with arm_failure and the vehicle drives home.
    assert fleet.control("FAIL pick") == "FAILING"
    job = stack.api("POST", "/jobs", SINGLE_FLOOR)
    failed = stack.wait_for(lambda: job_done(stack, job["id"]), timeout=60)
    assert (failed["robot_id"], failed["status"], failed["reason"]) == (
        "V1",
        "failed",
        "arm_failure",
    )
    assert "pick at st_sample_prep failed" in events(failed, "problem")[0]["detail"]
    stack.wait_for(lambda: on_charger(stack, "V1"), timeout=60)

    # A FATAL vehicle error: the job fails (vehicle_error), the vehicle stops and shows error.
    job = stack.api("POST", "/jobs", FAR_ON_FLOOR_2)
    stack.wait_for(
        lambda: stack.api("GET", f"/jobs/{job['id']}")["phase"] == "to_source", timeout=30
    )
    assert fleet.control("FATAL laserScannerDirty") == "FATAL"
    failed = stack.wait_for(lambda: job_done(stack, job["id"]), timeout=60)
    assert (failed["status"], failed["reason"]) == ("failed", "vehicle_error")
    assert "laserScannerDirty" in events(failed, "problem")[0]["detail"]
    stack.wait_for(lambda: stack.api("GET", "/robots/V1")["status"] == "error", timeout=30)
    assert fleet.control("CLEAR") == "CLEARED"
    # Out of error: idle, or charging where the error stopped it before it left the charger.
    stack.wait_for(
        lambda: stack.api("GET", "/robots/V1")["status"] in ("idle", "charging"), timeout=30
    )

    # The connection drops without a DISCONNECT: the broker's last will says so; the robot is
    # disconnected and its job fails after the disconnect timeout, as for a LabFleet robot.
    # Its reports stopped first: the fleet never saw it take the order, yet it drives it.
    assert fleet.control("MUTE") == "MUTED"
    job = stack.api("POST", "/jobs", UP)
    stack.wait_for(lambda: stack.api("GET", f"/jobs/{job['id']}")["robot_id"] == "V1", timeout=30)
    stack.wait_for(lambda: fleet.control("STATUS").endswith(f" job-{job['id']}"), timeout=30)
    assert fleet.control("DROP") == "DROPPED"
    stack.wait_for(lambda: not stack.api("GET", "/robots/V1")["connected"], timeout=30)

    def last_will() -> bool:  # the recorder hears the broker on its own subscription
        said = [json.loads(m.payload) for m in fleet.recorder.on("/V1/connection")]
        return said[-1]["connectionState"] == "CONNECTIONBROKEN"

    stack.wait_for(last_will, timeout=10)
    failed = stack.wait_for(lambda: job_done(stack, job["id"]), timeout=60)
    assert failed["status"] == "failed" and failed["reason"] == "robot_disconnected"
    assert fleet.control("RECONNECT") == "RECONNECTING"
    stack.wait_for(lambda: stack.api("GET", "/robots/V1")["connected"], timeout=30)
    # It picked the plate while offline: it comes home with it, is told to put it back at
    # the source (`return_payload`, as a LabFleet robot is), and only then takes work again.
    stack.wait_for(lambda: on_charger(stack, "V1"), timeout=120)
    kinds = [e["kind"] for e in stack.api("GET", f"/jobs/{job['id']}")["events"]]
    assert "disconnected" in kinds and "failed" in kinds
    assert_every_message_validates(fleet.recorder, fleet.injected)
