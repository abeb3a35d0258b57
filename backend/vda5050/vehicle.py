"""One VDA 5050 vehicle as a robot session of the fleet hub (issue 22).

To the hub a vehicle is a robot like one that runs the LabFleet agent: a `Connection`
whose outbox the session drains (instead of a websocket writer), a `hello` when the
vehicle comes ONLINE, `state` reports made from its VDA 5050 state, job events, lease
requests and releases — so dispatch (highest battery), leases, disconnect timeouts, alerts
and webhooks treat both kinds the same. The session plays the MFS for the vehicle (paper 2):
the hub's `assign_job` becomes one order (`orders.Plan`: charger -> source (pick) ->
destination (drop) -> charger, 3.3.2 a-f) whose base it releases gate by gate, opening
doors through their controllers and riding elevators through the AEC under the same lease
LabFleet robots take (3.4); `cancel_job` becomes `cancelOrder` (`runner.OrderRunner`).
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import math
import time
from collections import Counter
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from pydantic import ValidationError

from backend.fleet.robots import Connection
from backend.vda5050.orders import cabin_of, floor_of
from backend.vda5050.runner import OrderRunner, Progress, Run
from robot_agent import protocol as p
from robot_agent.localization import normalize_angle

if TYPE_CHECKING:
    from backend.vda5050.bridge import Vda5050Bridge

log = logging.getLogger("labfleet.vda5050")

ONLINE = "ONLINE"


@dataclass(frozen=True, slots=True)
class Identity:
    manufacturer: str
    serial: str

    def __str__(self) -> str:
        return f"{self.manufacturer}/{self.serial}"


class VehicleSession(OrderRunner):
    """The fleet's side of one VDA 5050 vehicle (see the module's docstring)."""

    def __init__(self, bridge: Vda5050Bridge, robot_id: str, identity: Identity) -> None:
        self.bridge = bridge
        self.hub = bridge.hub
        self.robot_id = robot_id
        self.identity = identity
        self.conn: Connection | None = None
        self.state: dict[str, Any] | None = None
        self.state_fresh = False  # a state came since the vehicle was last (re)connected
        self.invalid: Counter[str] = Counter()
        self.headers: dict[str, int] = {}  # topic -> last headerId accepted
        self.run: Run | None = None
        self.progress: Progress | None = None
        self.map_version: int | None = None
        self.payload: p.Payload | None = None  # the plate on board, as the fleet knows it
        self.inside: str | None = None  # the car the vehicle stands in
        self.leases: set[str] = set()  # cars whose lease the vehicle holds
        self.granted: set[str] = set()
        self.claims: set[str] = set()  # cars asked for (granted or queued)
        self._seq = itertools.count(int(time.time() * 1000))
        self._event_seqs: dict[int, int] = {}
        self._unsent: list[p.Message] = []  # job events while detached (hard state)
        self._attach_lock = asyncio.Lock()
        self._drain: asyncio.Task[None] | None = None
        self._wake = asyncio.Event()
        self._home_orders = itertools.count(1)

    @property
    def order_id(self) -> str | None:
        return self.progress.order_id if self.progress else None

    def __repr__(self) -> str:
        return f"VehicleSession({self.robot_id}, {self.identity})"

    # ------------------------------------------------------------ checks

    def check_header(self, topic: str, body: dict[str, Any]) -> None:
        """Refuse a headerId not above the last one of its topic; ONLINE starts anew."""
        from backend.vda5050.bridge import Refused

        header_id = int(body["headerId"])
        if topic == "connection" and body.get("connectionState") == ONLINE:
            self.headers = {}
        last = self.headers.get(topic)
        if last is not None and header_id <= last:
            raise Refused(
                "out_of_order", f"$.headerId {header_id} is not after {last} ({topic})", self
            )
        self.headers[topic] = header_id

    # ------------------------------------------------------------ from the vehicle

    async def on_connection(self, body: dict[str, Any]) -> None:
        state = body["connectionState"]
        if state == ONLINE:
            self.state_fresh = False  # back (perhaps without a last will): the state kept is old
            await self._attach()
        else:
            await self._detach(f"VDA 5050 connection {state}")

    async def on_state(self, body: dict[str, Any]) -> None:
        try:
            report = self._report(body)
        except (ValidationError, ValueError) as exc:
            from backend.vda5050.bridge import Refused

            raise Refused("schema", f"state does not fit the map: {exc}"[:300], self) from None
        self.state = body
        self.state_fresh = True
        left = self._track_car(body)
        report.elevator = self.inside
        self._wake.set()
        if self.conn is None:
            await self._attach()
        conn = self.conn
        if conn is not None:
            conn.last_heard = time.monotonic()
            self.hub.state_report(conn, report)
        if left is not None:
            await self._send(p.LeaseRelease(seq=next(self._seq), elevator_id=left))

    async def on_factsheet(self, body: dict[str, Any]) -> None:
        await self.hub.submit(self.hub.robots.take_factsheet, self.robot_id, body)

    def _report(self, body: dict[str, Any]) -> p.State:
        """The vehicle's VDA 5050 state as the fleet's soft state (`protocol.State`)."""
        pose = None
        position = body.get("agvPosition")
        if position is not None and position.get("positionInitialized", True):
            floor = floor_of(position["mapId"])
            current = self.hub.map
            if current is None or floor not in current.index.floors:
                raise ValueError(f"$.agvPosition.mapId {position['mapId']!r} is no floor")
            reference = current.index.floors[floor].reference
            pose = p.Pose(
                x=position["x"] + reference.x,
                y=position["y"] + reference.y,
                theta=normalize_angle(math.degrees(position["theta"])),
                floor=floor,
            )
        battery = body["batteryState"]
        batteries = [
            p.Battery(
                name="main",
                percent=max(0.0, min(100.0, float(battery["batteryCharge"]))),
                charging=bool(battery["charging"]),
            )
        ]
        fatal = any(e["errorLevel"] == "FATAL" for e in body["errors"])
        if fatal:
            status: p.RobotStatus = "error"
        elif self.run is not None or body["driving"]:
            status = "executing"
        elif battery["charging"]:
            status = "charging"
        else:
            status = "idle"
        payload = None
        if body.get("loads"):
            payload = self.payload or p.Payload()
        return p.State(
            seq=next(self._seq),
            status=status,
            pose=pose,
            batteries=batteries,
            job_id=self.run.job_id if self.run else None,
            phase=self.run.phase if self.run else None,
            map_version=self.map_version,
            payload=payload,
            elevator=self.inside,
        )

    def _track_car(self, body: dict[str, Any]) -> str | None:
        """In a car while its last node is a cabin node; the car it left, if its lease
        is to end now."""
        current = self.hub.map
        inside = cabin_of(current.building, body["lastNodeId"]) if current else None
        was, self.inside = self.inside, inside
        if was is not None and inside is None:
            if self.run is not None:
                self.run.in_car = None
                if self.run.door_holder is not None:
                    self.run.door_holder.cancel()
            if was in self.leases:
                self.leases.discard(was)
                self.granted.discard(was)
                self.claims.discard(was)
                return was
        return None

    # ------------------------------------------------------------ the hub's session

    def _hello(self) -> p.Hello:
        return p.Hello(
            seq=next(self._seq),
            robot_id=self.robot_id,
            agent_version=f"vda5050 {self.identity}",
            map_version=self.map_version,
            active_jobs=[self.run.job_id] if self.run and self.run.job_id is not None else [],
            payload=self.payload if self.state and self.state.get("loads") else None,
            elevator=self.inside,
            leases=sorted(self.leases),
        )

    async def _attach(self) -> None:
        async with self._attach_lock:
            if self.conn is not None:
                return
            conn = Connection(robot_id=self.robot_id, ip=f"vda5050 {self.identity}"[:64])
            self.conn = conn
            self._drain = asyncio.create_task(self._drain_outbox(conn), name=f"vda5050 {self}")
            await self.hub.call(self.hub.robot_connected, conn, self._hello())
            unsent, self._unsent = self._unsent, []
            for message in unsent:
                await self._send(message)
            self._wake.set()
            robot = self.hub.robots.live.get(self.robot_id)
            if robot is not None and robot.factsheet is None:
                # Its retained factsheet came before it was registered (or never).
                await self.instant(
                    {
                        "actionType": "factsheetRequest",
                        "actionId": f"factsheet-{next(self._seq)}",
                        "blockingType": "NONE",
                    }
                )

    async def _detach(self, why: str) -> None:
        conn, self.conn = self.conn, None
        self.state_fresh = False
        if conn is None:
            return
        log.info("robot %s (VDA 5050 %s): %s", self.robot_id, self.identity, why)
        conn.close()
        self._wake.set()
        await self.hub.submit(self.hub.robot_disconnected, conn, why)

    async def close(self) -> None:
        if self.run is not None and self.run.task is not None:
            self.run.task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self.run.task
        if self.conn is not None:
            self.conn.close()
        if self._drain is not None:
            self._drain.cancel()

    async def _send(self, message: p.Message) -> None:
        """To the hub, as the robot's websocket would; job events wait for a session."""
        conn = self.conn
        if conn is None:
            if isinstance(message, p.JobEvent):
                self._unsent.append(message)
            return
        await self.hub.submit(self.hub.on_message, message, conn)

    async def _drain_outbox(self, conn: Connection) -> None:
        """The hub's messages to this robot (what a websocket writer would send)."""
        while True:
            text = await conn.outbox.get()
            if text is None:  # the hub closed the session (replaced, silent, revoked)
                if self.conn is conn:
                    self.conn = None
                return
            try:
                message = p.parse_to_agent(text)
                await self._on_hub(message)
            except Exception:  # a bug must not stop the session
                log.exception("robot %s: hub message failed: %s", self.robot_id, text[:200])

    async def _on_hub(self, message: p.Message) -> None:
        if isinstance(message, p.MapUpdate):
            self.map_version = message.map_version
            await self._send(p.MapAck(seq=next(self._seq), map_version=message.map_version))
        elif isinstance(message, p.AssignJob):
            await self._on_assign(message)
        elif isinstance(message, p.CancelJob):
            await self._send(p.Ack(seq=next(self._seq), ack_seq=message.seq))
            if self.run is not None and self.run.job_id == message.job_id:
                self.run.cancel_requested = True
                self._wake.set()
        elif isinstance(message, p.ReturnPayload):
            await self._on_return(message)
        elif isinstance(message, p.LeaseGranted):
            self.granted.add(message.elevator_id)
            self.leases.add(message.elevator_id)
            self._wake.set()
        elif isinstance(message, p.ErrorReply):
            log.warning(
                "robot %s: the hub refused %s: %s", self.robot_id, message.ref_seq, message.message
            )

    async def _on_assign(self, message: p.AssignJob) -> None:
        if self.run is not None and self.run.job_id == message.job_id:
            await self._send(p.Ack(seq=next(self._seq), ack_seq=message.seq))  # retransmission
            return
        busy = None
        if self.run is not None:
            busy = f"busy with order {self.run.order_id}"
        elif self.state is None:
            busy = "no state from the vehicle yet"
        elif self.state.get("loads"):
            busy = "a load is on the vehicle"
        if busy is not None:
            await self._send(
                p.ErrorReply(seq=next(self._seq), code="busy", message=busy, ref_seq=message.seq)
            )
            return
        self.run = Run(message.job_id, message.order_id)
        await self._send(p.Ack(seq=next(self._seq), ack_seq=message.seq))
        await self._emit("accepted")
        self.run.task = asyncio.create_task(
            self._guarded(self._transport(message), f"job {message.job_id}"),
            name=f"vda5050 job {message.job_id}",
        )

    async def _on_return(self, message: p.ReturnPayload) -> None:
        await self._send(p.Ack(seq=next(self._seq), ack_seq=message.seq))
        if self.run is not None:
            return  # the hub asks again when the vehicle is free
        self._event_seqs[message.job_id] = message.event_seq_from - 1
        self.run = Run(message.job_id, f"job-{message.job_id}-return")
        self.run.task = asyncio.create_task(
            self._guarded(self._put_back(message), f"return of job {message.job_id}"),
            name=f"vda5050 return {message.job_id}",
        )

    # ------------------------------------------------------------ events

    async def _emit(
        self,
        kind: p.JobEventKind,
        phase: p.Phase | None = None,
        reason: p.ProblemReason | None = None,
        detail: str = "",
    ) -> None:
        run = self.run
        if run is None or run.job_id is None:
            return
        seq = self._event_seqs.get(run.job_id, 0) + 1
        self._event_seqs[run.job_id] = seq
        if kind in ("finished", "failed", "cancelled"):
            run.reported_end = True
        await self._send(
            p.JobEvent(
                seq=next(self._seq),
                job_id=run.job_id,
                event_seq=seq,
                kind=kind,
                phase=phase,
                reason=reason,
                detail=detail,
                map_version=self.map_version,
            )
        )

    async def _phase(self, phase: p.Phase, detail: str = "") -> None:
        run = self.run
        if run is not None and run.phase != phase:
            run.phase = phase
            if phase in ("to_source", "to_destination", "to_charger"):
                run.leg = phase
            await self._emit("phase", phase=phase, detail=detail)

    async def instant(self, *actions: dict[str, Any]) -> None:
        body = {**self.bridge.header(self.identity, "instantActions"), "actions": list(actions)}
        await self.bridge.publish(self.identity, "instantActions", body)

    async def pause(self, paused: bool) -> None:
        """startPause / stopPause (an operator's pause of the vehicle)."""
        kind = "startPause" if paused else "stopPause"
        await self.instant(
            {"actionType": kind, "actionId": f"{kind}-{next(self._seq)}", "blockingType": "HARD"}
        )

    def _loaded(self) -> bool:
        return bool((self.state or {}).get("loads"))

    def _push_state(self) -> None:
        """Report the state again now (status idle once the run ended)."""
        if self.state is not None and self.conn is not None:
            with contextlib.suppress(ValidationError, ValueError):
                self.hub.state_report(self.conn, self._report(self.state))
