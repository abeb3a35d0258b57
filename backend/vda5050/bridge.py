"""The VDA 5050 master control's MQTT side: one client, every vehicle of one interface.

Subscribes to `<interface>/v2/+/+/{state,connection,factsheet}` and checks each message
before a vehicle session sees it: size (`LABFLEET_VDA5050_MAX_MESSAGE_BYTES`), JSON, the
official 2.1.0 schema of its topic, the identity in the topic against the body's, a
registered vehicle, and a `headerId` greater than the last one of that topic (a vehicle that
comes ONLINE again starts its counters anew). A refused message is counted by reason (and per
vehicle), logged with the robot and the JSON path at fault, and ignored. Everything the
master control publishes is checked against its schema first; an invalid message is a bug
and is never sent. The counts are `GET /api/v1/vda5050`.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import os
import time
from collections import Counter
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any
from urllib.parse import urlsplit

from backend.fleet.hub import FleetHub
from backend.schemas.vda5050 import Vda5050Status, Vda5050VehicleStatus
from backend.settings import Settings
from backend.vda5050 import schemas
from backend.vda5050.orders import Planner
from backend.vda5050.vehicle import Identity, VehicleSession

log = logging.getLogger("labfleet.vda5050")

INDEX_RELOAD_S = 1.0  # an unknown serial re-reads the registered vehicles at most this often
LOG_BURST = 20  # invalid messages logged per minute (all are counted)
SUBSCRIBED: tuple[schemas.Topic, ...] = ("state", "connection", "factsheet")


class Refused(Exception):
    """An incoming message the bridge ignores: `reason` is the counter, text says why."""

    def __init__(self, reason: str, text: str, session: VehicleSession | None = None) -> None:
        super().__init__(text)
        self.reason = reason
        self.text = text
        self.session = session


def broker_address(url: str) -> tuple[str, int]:
    """(host, port) of `mqtt://host[:port]` (ValueError naming the problem)."""
    parsed = urlsplit(url)
    if parsed.scheme not in ("mqtt", "tcp") or not parsed.hostname:
        raise ValueError(f"LABFLEET_VDA5050_BROKER_URL {url!r}: expected mqtt://host[:port]")
    return parsed.hostname, parsed.port or 1883


@dataclass
class Stats:
    received: int = 0
    accepted: int = 0
    published: int = 0
    invalid: Counter[str] = field(default_factory=Counter)
    unknown_serials: dict[str, None] = field(default_factory=dict)  # newest last
    logged: list[float] = field(default_factory=list)


class Vda5050Bridge:
    """Runs the MQTT client and the vehicle sessions; owned by the server's lifespan."""

    def __init__(self, hub: FleetHub, settings: Settings) -> None:
        assert settings.vda5050_broker_url is not None
        self.hub = hub
        self.settings = settings
        self.broker = broker_address(settings.vda5050_broker_url)
        self.interface = settings.vda5050_interface
        self.stats = Stats()
        self.sessions: dict[tuple[str, str], VehicleSession] = {}  # (manufacturer, serial)
        self.connected = False
        self._client: Any = None
        self._task: asyncio.Task[None] | None = None
        self._index_at = -INDEX_RELOAD_S
        self._headers: Counter[tuple[str, str, str]] = Counter()  # outgoing, per topic
        self._planners: dict[int, Planner] = {}

    # ------------------------------------------------------------ lifecycle

    async def start(self) -> None:
        self._task = asyncio.create_task(self._run(), name="vda5050-bridge")

    async def stop(self) -> None:
        for session in self.sessions.values():
            await session.close()
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task

    async def _run(self) -> None:
        import aiomqtt

        backoff = 0.2
        while True:
            try:
                async with aiomqtt.Client(
                    self.broker[0],
                    self.broker[1],
                    identifier=f"labfleet-{self.interface}-{os.getpid()}"[:60],
                    keepalive=10,
                    max_queued_incoming_messages=10_000,
                ) as client:
                    self._client = client
                    self.connected = True
                    backoff = 0.2
                    for topic in SUBSCRIBED:
                        await client.subscribe(f"{self.interface}/v2/+/+/{topic}", qos=1)
                    log.info("VDA 5050 master control on %s:%d", *self.broker)
                    async for message in client.messages:
                        await self.receive(str(message.topic), message.payload)
            except aiomqtt.MqttError as exc:
                log.warning("VDA 5050 broker %s:%d: %s", *self.broker, exc)
            finally:
                self._client = None
                self.connected = False
            await asyncio.sleep(backoff)
            backoff = min(backoff * 2, 5.0)

    # ------------------------------------------------------------ incoming

    async def receive(self, topic: str, payload: Any) -> None:
        """Check one incoming message and hand it to its vehicle; never raises."""
        self.stats.received += 1
        try:
            session, kind, body = self._check(topic, payload)
        except Refused as refused:
            self._refused(topic, refused)
            return
        self.stats.accepted += 1
        try:
            if kind == "state":
                await session.on_state(body)
            elif kind == "connection":
                await session.on_connection(body)
            elif kind == "factsheet":
                await session.on_factsheet(body)
        except Exception:  # a bug must not stop the bridge; the message is dropped
            log.exception("VDA 5050 %s of robot %s failed", kind, session.robot_id)

    def _check(self, topic: str, payload: Any) -> tuple[VehicleSession, str, dict[str, Any]]:
        parts = topic.split("/")
        if len(parts) != 5 or parts[1] != schemas.MAJOR or parts[4] not in SUBSCRIBED:
            raise Refused("topic", f"unexpected topic {topic[:200]!r}")
        _, _, manufacturer, serial, kind = parts
        session = self._session(manufacturer, serial)
        if not isinstance(payload, bytes | bytearray | str):
            raise Refused("bad_json", "payload is not text", session)
        if len(payload) > self.settings.vda5050_max_message_bytes:
            raise Refused(
                "too_large",
                f"{len(payload)} bytes exceed {self.settings.vda5050_max_message_bytes}",
                session,
            )
        try:
            body = json.loads(payload)
        except (ValueError, RecursionError) as exc:
            raise Refused("bad_json", f"not JSON: {str(exc)[:200]}", session) from None
        if not isinstance(body, dict):
            raise Refused("bad_json", "not a JSON object", session)
        problem = schemas.problem(kind, body)  # type: ignore[arg-type]
        if problem is not None:
            raise Refused("schema", f"not a valid {kind}: {problem}", session)
        if body["manufacturer"] != manufacturer or body["serialNumber"] != serial:
            raise Refused(
                "identity",
                f"$.manufacturer/$.serialNumber {body['manufacturer']}/{body['serialNumber']} "
                f"differ from the topic's {manufacturer}/{serial}",
                session,
            )
        if session is None:
            key = f"{manufacturer}/{serial}"
            self.stats.unknown_serials.pop(key, None)
            self.stats.unknown_serials[key] = None
            while len(self.stats.unknown_serials) > 20:
                del self.stats.unknown_serials[next(iter(self.stats.unknown_serials))]
            raise Refused("unknown_vehicle", f"no robot is vehicle {key}")
        if "headerId" in body:
            session.check_header(kind, body)
        return session, kind, body

    def _refused(self, topic: str, refused: Refused) -> None:
        self.stats.invalid[refused.reason] += 1
        robot = "-"
        if refused.session is not None:
            refused.session.invalid[refused.reason] += 1
            robot = refused.session.robot_id
        now = time.monotonic()
        self.stats.logged = [t for t in self.stats.logged if now - t < 60.0]
        if len(self.stats.logged) < LOG_BURST:
            self.stats.logged.append(now)
            log.warning(
                "VDA 5050 message ignored (robot %s, topic %s): %s: %s",
                robot,
                topic[:200],
                refused.reason,
                refused.text,
            )

    def _session(self, manufacturer: str, serial: str) -> VehicleSession | None:
        """The session of a registered vehicle; an unknown one re-reads the robots (at most
        once a second, so a flood of unknown serials costs nothing)."""
        session = self.sessions.get((manufacturer, serial))
        if session is not None:
            return session
        now = time.monotonic()
        if now - self._index_at < INDEX_RELOAD_S:
            return None
        self._index_at = now
        for robot in self.hub.robots.live.values():
            identity = robot.vda5050
            if robot.kind != "vda5050" or not identity:
                continue
            if identity.get("interface_name", self.interface) != self.interface:
                continue
            key = (identity["manufacturer"], identity["serial_number"])
            if key not in self.sessions or self.sessions[key].robot_id != robot.id:
                self.sessions[key] = VehicleSession(self, robot.id, Identity(*key))
        return self.sessions.get((manufacturer, serial))

    # ------------------------------------------------------------ outgoing

    def header(self, identity: Identity, topic: str) -> dict[str, Any]:
        """The header of the next message to `identity` on `topic` (headerId per topic)."""
        key = (identity.manufacturer, identity.serial, topic)
        header_id = self._headers[key]
        self._headers[key] += 1
        return {
            "headerId": header_id,
            "timestamp": datetime.now(UTC)
            .isoformat(timespec="milliseconds")
            .replace("+00:00", "Z"),
            "version": schemas.VERSION,
            "manufacturer": identity.manufacturer,
            "serialNumber": identity.serial,
        }

    async def publish(self, identity: Identity, topic: schemas.Topic, body: dict[str, Any]) -> bool:
        """Check `body` against its schema and publish it; False if it could not be sent."""
        schemas.check(topic, body)
        client = self._client
        if client is None:
            log.warning("VDA 5050 %s to %s not sent: no broker connection", topic, identity)
            return False
        name = f"{self.interface}/{schemas.MAJOR}/{identity.manufacturer}/{identity.serial}/{topic}"
        try:
            await client.publish(name, json.dumps(body), qos=0)
        except Exception as exc:  # aiomqtt.MqttError: the broker went away meanwhile
            log.warning("VDA 5050 %s to %s not sent: %s", topic, identity, exc)
            return False
        self.stats.published += 1
        return True

    # ------------------------------------------------------------ map and controllers

    def planner(self, version: int | None = None) -> Planner | None:
        """The order planner of map `version` (the current one if None or not loaded)."""
        current = self.hub.map
        if current is None:
            return None
        if version is None or version != current.version:
            version = current.version  # the hub keeps only the current map in memory
        if version not in self._planners:
            self._planners = {version: Planner(current.index, current.routes())}
        return self._planners[version]

    def controller(self, element_id: str, from_map: str | None) -> tuple[str, int] | None:
        """host, port of a door's or elevator's controller: the setting, else the map's."""
        text = self.settings.vda5050_controllers.get(element_id) or from_map
        if not text:
            return None
        host, _, port = text.rpartition(":")
        if not host or not port.isdigit() or int(port) == 0:
            return None
        return host, int(port)

    # ------------------------------------------------------------ views

    def status(self) -> Vda5050Status:
        return Vda5050Status(
            enabled=True,
            broker=f"{self.broker[0]}:{self.broker[1]}",
            interface=self.interface,
            connected=self.connected,
            received=self.stats.received,
            accepted=self.stats.accepted,
            published=self.stats.published,
            invalid=dict(self.stats.invalid),
            unknown_vehicles=list(self.stats.unknown_serials),
            vehicles=[
                Vda5050VehicleStatus(
                    robot_id=s.robot_id,
                    manufacturer=s.identity.manufacturer,
                    serial_number=s.identity.serial,
                    online=s.conn is not None,
                    order_id=s.order_id,
                    invalid=dict(s.invalid),
                )
                for s in sorted(self.sessions.values(), key=lambda s: s.robot_id)
            ],
        )

    def session_of(self, robot_id: str) -> VehicleSession | None:
        return next((s for s in self.sessions.values() if s.robot_id == robot_id), None)
