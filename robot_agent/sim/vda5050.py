"""A simulated VDA 5050 2.1 vehicle in the simulated building (issue 22).

A vendor's vehicle as the master control meets it on MQTT: it has its own localization
(here: the true pose of its `SimRobot` in the world) and its own control (closed loop to
each node: turn, drive, again), follows the released base of its order node by node,
executes `pick`/`drop` at nodes with the world's arm, and takes the instant actions
`cancelOrder` (stops at the next node), `startPause`/`stopPause` and `factsheetRequest`.
Doors and elevator cars of the world stop it like any robot; a car carries it to another
floor, where it "spawns on the lift node of the target floor's map" (VDA 5050 6.6): an
edge whose end node lies on another map is traversed once the vehicle is there.

Topics `<interface>/v2/<manufacturer>/<serial>/...`: it publishes `connection` (ONLINE
retained; the broker's last will says CONNECTIONBROKEN), `factsheet` (retained) and `state`
every `state_interval_s` real seconds and at once on every change.

A control port (TCP lines, like the RMC's) lets tests steer faults: `FAIL <pick|drop>` makes
the next such action fail, `FATAL <errorType>` reports a FATAL error (it stops at the next
node until `CLEAR`), `MUTE` stops its state reports while it goes on taking orders and
driving (a link that fails one way first), `DROP` cuts the connection without a DISCONNECT
(the broker then publishes the last will), `RECONNECT` connects again (and reports again),
`STATUS` answers `OK STATUS <online> <orderId>`.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
import socket
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any

from robot_agent.localization import normalize_angle
from robot_agent.sim.errors import ArmError
from robot_agent.sim.lines import BadRequest, arity, serve_lines
from robot_agent.sim.robot import MotionError, SimRobot

if TYPE_CHECKING:  # the world starts vehicles: no import back at run time
    from robot_agent.sim.world import World

log = logging.getLogger("labfleet.sim.vda5050")

VERSION = "2.1.0"
NODE_TOLERANCE_M = 0.02  # the vehicle's own control gets it this close to a node
BLOCKED_RETRY_S = 0.5  # world seconds between tries past an obstacle (a shut door)


@dataclass(frozen=True, slots=True)
class VehicleSpec:
    """A VDA 5050 vehicle to simulate: its serial number (also its id in the world)."""

    serial: str
    manufacturer: str = "SimVendor"
    charger: str | None = None
    battery: float = 100.0


@dataclass
class _OrderNode:
    node_id: str
    sequence_id: int
    released: bool
    x: float | None
    y: float | None
    map_id: str | None
    actions: list[dict[str, Any]]

    def state(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "nodeId": self.node_id,
            "sequenceId": self.sequence_id,
            "released": self.released,
        }
        if self.x is not None and self.y is not None and self.map_id is not None:
            out["nodePosition"] = {"x": self.x, "y": self.y, "theta": 0.0, "mapId": self.map_id}
        return out


@dataclass
class _OrderEdge:
    edge_id: str
    sequence_id: int
    released: bool

    def state(self) -> dict[str, Any]:
        return {"edgeId": self.edge_id, "sequenceId": self.sequence_id, "released": self.released}


@dataclass
class _Headers:
    counters: dict[str, int] = field(default_factory=dict)

    def next(self, topic: str) -> int:
        self.counters[topic] = self.counters.get(topic, -1) + 1
        return self.counters[topic]


def now_iso() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


class SimVehicle:
    """One simulated VDA 5050 vehicle: its MQTT session, order executor and control port."""

    def __init__(
        self,
        world: World,
        robot: SimRobot,
        spec: VehicleSpec,
        interface: str,
        broker: tuple[str, int],
        state_interval_s: float = 1.0,
    ) -> None:
        self.world = world
        self.robot = robot
        self.spec = spec
        self.interface = interface
        self.broker = broker
        self.state_interval_s = state_interval_s
        self.base = f"{interface}/v2/{spec.manufacturer}/{spec.serial}"
        self.headers = _Headers()
        self.order_id = ""
        self.order_update_id = 0
        self.nodes: list[_OrderNode] = []  # not yet traversed, in order
        self.edges: list[_OrderEdge] = []
        self.last_node_id = world.start_nodes.get(robot.id, "")
        self.last_node_seq = 0
        self.action_states: dict[str, dict[str, Any]] = {}
        self.errors: list[dict[str, Any]] = []
        self.driving = False
        self.paused = False
        self.cancelling: str | None = None  # actionId of a cancelOrder in progress
        self.fail_next: set[str] = set()  # action types whose next run fails
        self.online = False
        self.want_online = True
        self.muted = False  # no state reports until RECONNECT
        self._client: Any = None
        self._changed = asyncio.Event()  # publish a state now
        self._work = asyncio.Event()  # the executor has something new to look at
        self._reconnect = asyncio.Event()
        self._tasks: list[asyncio.Task[None]] = []
        self._here: _OrderNode | None = None  # the first node of a new order
        self._factsheet_due = False
        self._on_edge = False  # between two nodes (driving, or paused on the way)
        self.fatal = False  # a FATAL error: it stops at the next node until CLEAR

    # ------------------------------------------------------------------ lifecycle

    def start(self) -> None:
        self._tasks = [
            asyncio.create_task(self._session_loop(), name=f"vda5050 {self.spec.serial}"),
            asyncio.create_task(self._execute(), name=f"vda5050 drive {self.spec.serial}"),
        ]

    async def close(self) -> None:
        self.want_online = False
        if self._client is not None:
            with contextlib.suppress(Exception):
                await self._publish_connection("OFFLINE")
        for task in self._tasks:
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)

    async def _session_loop(self) -> None:
        import aiomqtt  # the server extra; only a simulated VDA 5050 vehicle needs it

        backoff = 0.2
        while True:
            if not self.want_online:
                self._reconnect.clear()
                await self._reconnect.wait()
                continue
            will = aiomqtt.Will(
                f"{self.base}/connection",
                json.dumps(self._connection_message("CONNECTIONBROKEN")),
                qos=1,
                retain=True,
            )
            try:
                async with aiomqtt.Client(
                    self.broker[0],
                    self.broker[1],
                    identifier=f"sim-{self.interface}-{self.spec.serial}"[:60],
                    will=will,
                    keepalive=10,
                ) as client:
                    self._client = client
                    self.online = True
                    backoff = 0.2
                    await client.subscribe(f"{self.base}/order", qos=0)
                    await client.subscribe(f"{self.base}/instantActions", qos=0)
                    await self._publish_connection("ONLINE")
                    await self._publish("factsheet", self.factsheet(), retain=True)
                    publisher = asyncio.create_task(self._publish_states())
                    try:
                        async for message in client.messages:
                            self._on_message(str(message.topic), message.payload)
                    finally:
                        publisher.cancel()
                        with contextlib.suppress(asyncio.CancelledError):
                            await publisher
            except aiomqtt.MqttError as exc:
                log.info("vehicle %s: MQTT connection ended: %s", self.spec.serial, exc)
            finally:
                self._client = None
                self.online = False
            await asyncio.sleep(backoff)
            backoff = min(backoff * 2, 2.0)

    def drop_connection(self) -> None:
        """Cut the TCP connection without a DISCONNECT: the broker sends the last will."""
        self.want_online = False
        client = self._client
        if client is None:
            return
        sock = client._client.socket()  # paho's socket: no public way to lose the network
        if sock is not None:
            with contextlib.suppress(OSError):
                sock.shutdown(socket.SHUT_RDWR)

    def reconnect(self) -> None:
        self.want_online = True
        self.muted = False
        self._reconnect.set()
        self.changed()

    # ------------------------------------------------------------------ publishing

    def _header(self, topic: str) -> dict[str, Any]:
        return {
            "headerId": self.headers.next(topic),
            "timestamp": now_iso(),
            "version": VERSION,
            "manufacturer": self.spec.manufacturer,
            "serialNumber": self.spec.serial,
        }

    def _connection_message(self, state: str) -> dict[str, Any]:
        return {**self._header("connection"), "connectionState": state}

    async def _publish_connection(self, state: str) -> None:
        await self._publish("connection", self._connection_message(state), retain=True, qos=1)

    async def _publish(
        self, topic: str, body: dict[str, Any], retain: bool = False, qos: int = 0
    ) -> None:
        client = self._client
        if client is not None:
            await client.publish(f"{self.base}/{topic}", json.dumps(body), qos=qos, retain=retain)

    async def _publish_states(self) -> None:
        """State every `state_interval_s` real seconds, and at once after a change."""
        while True:
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._changed.wait(), self.state_interval_s)
            self._changed.clear()
            if self._factsheet_due:
                self._factsheet_due = False
                await self._publish("factsheet", self.factsheet(), retain=True)
            if not self.muted:
                await self._publish("state", self.state())

    def changed(self) -> None:
        self._changed.set()

    def state(self) -> dict[str, Any]:
        robot = self.robot
        main, _aux, charging = self.world.power(robot)
        reference = self.world.index.floors[robot.floor].reference
        theta = math.radians(normalize_angle(robot.theta))
        return {
            **self._header("state"),
            "orderId": self.order_id,
            "orderUpdateId": self.order_update_id,
            "lastNodeId": self.last_node_id,
            "lastNodeSequenceId": self.last_node_seq,
            "driving": self.driving,
            "paused": self.paused,
            "operatingMode": "AUTOMATIC",
            "nodeStates": [n.state() for n in self.nodes],
            "edgeStates": [e.state() for e in self.edges],
            "agvPosition": {
                "x": round(robot.x - reference.x, 4),
                "y": round(robot.y - reference.y, 4),
                "theta": max(-math.pi, min(math.pi, theta)),
                "mapId": str(robot.floor),
                "positionInitialized": True,
            },
            "loads": [{"loadId": "plate", "loadType": "microplate"}] if robot.holding else [],
            "actionStates": list(self.action_states.values()),
            "batteryState": {"batteryCharge": round(main, 2), "charging": charging},
            "errors": list(self.errors),
            "safetyState": {"eStop": "NONE", "fieldViolation": False},
        }

    def factsheet(self) -> dict[str, Any]:
        s = self.world.settings
        return {
            **self._header("factsheet"),
            "typeSpecification": {
                "seriesName": "LabFleet simulated vehicle",
                "agvKinematic": "DIFF",
                "agvClass": "CARRIER",
                "maxLoadMass": 1.0,
                "localizationTypes": ["NATURAL"],
                "navigationTypes": ["AUTONOMOUS"],
            },
            "physicalParameters": {
                "speedMin": 0.0,
                "speedMax": s.max_speed,
                "accelerationMax": 0.5,
                "decelerationMax": 0.5,
                "heightMin": 0.8,
                "heightMax": 1.2,
                "width": 2 * s.robot_radius,
                "length": 2 * s.robot_radius,
            },
            "protocolLimits": {
                "maxStringLens": {},
                "maxArrayLens": {},
                "timing": {"minOrderInterval": 0.1, "minStateInterval": 0.1},
            },
            "protocolFeatures": {
                "optionalParameters": [],
                "agvActions": [
                    {"actionType": kind, "actionScopes": scopes}
                    for kind, scopes in (
                        ("pick", ["NODE"]),
                        ("drop", ["NODE"]),
                        ("cancelOrder", ["INSTANT"]),
                        ("startPause", ["INSTANT"]),
                        ("stopPause", ["INSTANT"]),
                        ("factsheetRequest", ["INSTANT"]),
                    )
                ],
            },
            "agvGeometry": {},
            "loadSpecification": {"loadPositions": ["gripper"]},
        }

    # ------------------------------------------------------------------ incoming

    def _on_message(self, topic: str, payload: Any) -> None:
        try:
            body = json.loads(payload)
        except (ValueError, TypeError):
            self._warn("validationError", "message is not JSON")
            return
        if not isinstance(body, dict):
            self._warn("validationError", "message is not a JSON object")
            return
        if topic.endswith("/order"):
            self._on_order(body)
        elif topic.endswith("/instantActions"):
            for action in body.get("actions") or []:
                if isinstance(action, dict):
                    self._on_instant(action)
        self.changed()

    def _warn(self, error_type: str, text: str, refs: list[dict[str, str]] | None = None) -> None:
        error: dict[str, Any] = {
            "errorType": error_type,
            "errorLevel": "WARNING",
            "errorDescription": text,
        }
        if refs:
            error["errorReferences"] = refs
        self.errors = [*self.errors[-9:], error]
        log.warning("vehicle %s: %s: %s", self.spec.serial, error_type, text)

    def _on_order(self, body: dict[str, Any]) -> None:
        order_id = str(body.get("orderId", ""))
        update_id = int(body.get("orderUpdateId", 0))
        nodes = [
            _OrderNode(
                str(n["nodeId"]),
                int(n["sequenceId"]),
                bool(n["released"]),
                (n.get("nodePosition") or {}).get("x"),
                (n.get("nodePosition") or {}).get("y"),
                (n.get("nodePosition") or {}).get("mapId"),
                list(n.get("actions") or []),
            )
            for n in sorted(body.get("nodes") or [], key=lambda n: n["sequenceId"])
        ]
        edges = [
            _OrderEdge(str(e["edgeId"]), int(e["sequenceId"]), bool(e["released"]))
            for e in sorted(body.get("edges") or [], key=lambda e: e["sequenceId"])
        ]
        if not nodes:
            self._warn("orderError", "an order without nodes")
            return
        refs = [{"referenceKey": "orderId", "referenceValue": order_id}]
        if order_id == self.order_id:
            if update_id <= self.order_update_id:
                return  # a repetition (or older): nothing new
            first = nodes[0]
            if first.sequence_id != self.last_node_seq and not any(
                n.sequence_id == first.sequence_id and n.released for n in self.nodes
            ):
                self._warn("orderUpdateError", "the update does not start at a base node", refs)
                return
            kept = [n for n in self.nodes if n.sequence_id < first.sequence_id]
            kept_edges = [e for e in self.edges if e.sequence_id < first.sequence_id]
            upcoming = [n for n in nodes if n.sequence_id > self.last_node_seq]
            self.nodes = kept + upcoming
            self.edges = kept_edges + [e for e in edges if e.sequence_id > self.last_node_seq]
        else:
            if any(n.released for n in self.nodes):
                self._warn("orderError", "a new order while the base is not finished", refs)
                return
            first = nodes[0]
            if not self._at(first):
                self._warn("orderError", f"the order starts at {first.node_id}, not here", refs)
                return
            self.order_id = order_id
            self.errors = [e for e in self.errors if e["errorType"] != "actionFailed"]
            self.last_node_id = first.node_id
            self.last_node_seq = first.sequence_id
            self.action_states = {}
            self.nodes = nodes[1:]
            self.edges = edges
            self._here = first  # its actions run before the vehicle moves on
        self.order_update_id = update_id
        for node in nodes:
            for action in node.actions:
                self.action_states.setdefault(
                    action["actionId"],
                    {
                        "actionId": action["actionId"],
                        "actionType": action["actionType"],
                        "actionStatus": "WAITING",
                    },
                )
        self._work.set()

    def _at(self, node: _OrderNode) -> bool:
        if node.node_id == self.last_node_id:
            return True
        if node.x is None or node.y is None or node.map_id != str(self.robot.floor):
            return False
        reference = self.world.index.floors[self.robot.floor].reference
        return (
            math.dist((node.x + reference.x, node.y + reference.y), (self.robot.x, self.robot.y))
            < 0.5
        )

    def _on_instant(self, action: dict[str, Any]) -> None:
        kind, action_id = action.get("actionType"), str(action.get("actionId", ""))
        status = "FINISHED"
        if kind == "cancelOrder":
            if not self.order_id or not (self.nodes or self._on_edge):
                self._warn(
                    "noOrderToCancel",
                    "no order to cancel",
                    [{"referenceKey": "actionId", "referenceValue": action_id}],
                )
                status = "FAILED"
            else:
                self._cancel_order()
                if self._on_edge:  # it stops at the node it is driving to
                    self.cancelling, status = action_id, "RUNNING"
        elif kind == "startPause":
            self.paused = True
            self.robot.stop_requested = True
        elif kind == "stopPause":
            self.paused = False
            self._work.set()
        elif kind == "factsheetRequest":
            self._factsheet_due = True  # the state publisher sends it
        else:
            status = "FAILED"
        self.action_states[action_id] = {
            "actionId": action_id,
            "actionType": str(kind),
            "actionStatus": status,
        }

    def _cancel_order(self) -> None:
        """Drop everything after the node being driven to (a vehicle paused on an edge
        finishes it once unpaused); the dropped nodes' waiting actions fail."""
        keep = 1 if self._on_edge and self.nodes else 0
        for node in self.nodes[keep:]:
            for action in node.actions:
                state = self.action_states.get(action["actionId"])
                if state is not None and state["actionStatus"] == "WAITING":
                    state["actionStatus"] = "FAILED"
        self.nodes = self.nodes[:keep]
        self.edges = self.edges[:keep]

    # ------------------------------------------------------------------ executing

    async def _execute(self) -> None:
        """Traverse the released base node by node; run each node's actions on arrival."""
        while True:
            if self._here is not None:
                here, self._here = self._here, None
                await self._run_node_actions(here)
                continue
            node = self.nodes[0] if self.nodes else None
            edge = self.edges[0] if self.edges else None
            blocked = self.paused or self.fatal
            if node is None or edge is None or not (node.released and edge.released) or blocked:
                self._work.clear()
                await self._work.wait()
                continue
            self.driving = self._on_edge = True
            self.changed()
            try:
                arrived = await self._traverse(node)
            finally:
                self.driving = False
            if not arrived:
                self.changed()
                continue  # paused on the way: go on once unpaused
            self._on_edge = False
            if self.nodes and self.nodes[0] is node:
                self.nodes.pop(0)
                self.edges.pop(0)
            self.last_node_id, self.last_node_seq = node.node_id, node.sequence_id
            if self.cancelling is not None:
                self.action_states[self.cancelling]["actionStatus"] = "FINISHED"
                self.cancelling = None
            self.changed()
            await self._run_node_actions(node)

    async def _traverse(self, node: _OrderNode) -> bool:
        """Get to `node`; False if paused on the way. An end node on another map is reached
        when the car has carried the vehicle there (VDA 5050: it spawns on the lift node)."""
        if node.x is None or node.y is None or node.map_id is None:
            return True  # a node without a position: nothing to drive
        floor = int(node.map_id)
        while self.robot.floor != floor:
            await self.world.clock.sleep(self.world.settings.poll)
            if self.paused:
                return False
        reference = self.world.index.floors[floor].reference
        target = (node.x + reference.x, node.y + reference.y)
        blocked = False
        while True:
            if self.paused:
                return False
            dx, dy = target[0] - self.robot.x, target[1] - self.robot.y
            distance = math.hypot(dx, dy)
            if distance < NODE_TOLERANCE_M:
                break
            try:
                turn = normalize_angle(math.degrees(math.atan2(dy, dx)) - self.robot.theta)
                if abs(turn) > 0.5:
                    await self.robot.rotate(turn, self.world)
                await self.robot.move(distance, self.world.settings.max_speed, self.world)
            except MotionError as exc:
                if exc.code != "blocked":
                    raise
                if not blocked:
                    self._warn("obstacleDetected", f"stopped {exc}")
                    blocked = True
                    self.changed()
                await self.world.clock.sleep(BLOCKED_RETRY_S)
        if blocked:
            self.errors = [e for e in self.errors if e["errorType"] != "obstacleDetected"]
        return True

    async def _run_node_actions(self, node: _OrderNode) -> None:
        for action in node.actions:
            action_id, kind = action["actionId"], action["actionType"]
            state = self.action_states.setdefault(
                action_id, {"actionId": action_id, "actionType": kind, "actionStatus": "WAITING"}
            )
            if state["actionStatus"] != "WAITING":
                continue
            if kind not in ("pick", "drop"):
                state["actionStatus"] = "FAILED"
                state["resultDescription"] = f"unknown action {kind}"
                continue
            state["actionStatus"] = "RUNNING"
            self.changed()
            try:
                if kind in self.fail_next:
                    self.fail_next.discard(kind)
                    await self.world.clock.sleep(self.world.settings.arm_time)
                    raise ArmError("gripper fault (injected)")
                await self.world.arm_transfer(self.robot, grasp=kind == "pick")
            except ArmError as exc:
                state["actionStatus"] = "FAILED"
                state["resultDescription"] = str(exc)
                self._warn(
                    "actionFailed",
                    f"{kind}: {exc}",
                    [{"referenceKey": "actionId", "referenceValue": action_id}],
                )
            else:
                state["actionStatus"] = "FINISHED"
            self.changed()

    # ------------------------------------------------------------------ control port

    async def control(self, words: list[str]) -> str:
        command = words[0].upper()
        if command == "FAIL":
            arity(words, 1, "FAIL <pick|drop>")
            if words[1] not in ("pick", "drop"):
                raise BadRequest("FAIL takes pick or drop")
            self.fail_next.add(words[1])
            return "OK FAILING"
        if command == "FATAL":
            arity(words, 1, "FATAL <errorType>")
            self.fatal = True
            self.errors = [
                *self.errors,
                {"errorType": words[1][:64], "errorLevel": "FATAL", "errorDescription": "injected"},
            ]
            self.changed()
            return "OK FATAL"
        if command == "CLEAR":
            arity(words, 0, "CLEAR")
            self.fatal = False
            self.errors = [e for e in self.errors if e["errorLevel"] != "FATAL"]
            self._work.set()
            self.changed()
            return "OK CLEARED"
        if command == "MUTE":
            arity(words, 0, "MUTE")
            self.muted = True
            return "OK MUTED"
        if command == "DROP":
            arity(words, 0, "DROP")
            self.drop_connection()
            return "OK DROPPED"
        if command == "RECONNECT":
            arity(words, 0, "RECONNECT")
            self.reconnect()
            return "OK RECONNECTING"
        if command == "STATUS":
            arity(words, 0, "STATUS")
            return f"OK STATUS {int(self.online)} {self.order_id or '-'}"
        if command == "PING":
            return "OK PONG"
        raise BadRequest(
            f"unknown request {words[0][:20]!r} (FAIL|FATAL|CLEAR|MUTE|DROP|RECONNECT|STATUS)"
        )

    async def serve_control(self, host: str, port: int) -> asyncio.Server:
        return await serve_lines(self.control, host, port, self.world.connections)
