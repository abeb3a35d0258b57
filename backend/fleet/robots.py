"""The fleet's robots: their tokens, live soft state (paper Table 3) and websocket connections.

`Roster` is the one owner of this state on the hub's owner task. Soft state (pose,
batteries, status, payload) changes on every report and is written to the database in
batches (`flush`); a robot's token and registration are written at once.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

from pydantic_core import to_json
from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.db.models import RobotRow
from backend.fleet.dispatcher import AVAILABLE_STATUSES
from backend.fleet.store import Store
from backend.schemas.robot import Robot, Vda5050Identity
from backend.security import new_robot_token, sha256_hex
from backend.states import RobotStatus
from robot_agent import protocol as p

ROBOTS = RobotRow.__table__
CLOSE_TOKEN_REVOKED = 4401  # what a bad token gets at the door (backend.api.sockets)


@dataclass(slots=True)
class RobotLive:
    """What the fleet knows of one robot now (soft state; the newest report wins)."""

    id: str
    name: str = ""
    ip: str | None = None
    connected: bool = False
    status: RobotStatus = RobotStatus.unknown
    batteries: list[p.Battery] = field(default_factory=list)
    pose: p.Pose | None = None
    phase: str | None = None
    map_version: int | None = None
    charger: str | None = None
    last_seen: datetime | None = None
    payload: p.Payload | None = None  # the plate on board (cargo is state)
    elevator: str | None = None  # the car it stands in, as it reports
    stargazer: p.StarGazerLink | None = None  # its serial StarGazer's link, as it reports
    paused: bool = False  # an operator's pause (the agent holds the robot)
    out_of_service: bool = False  # an operator's: dispatch skips it
    service_reason: str | None = None
    service_by: str | None = None
    service_since: datetime | None = None
    disconnected_since: float | None = None  # monotonic seconds
    battery_alerted: bool = False
    dirty: bool = False
    kind: str = "labfleet"  # or "vda5050" (backend/vda5050)
    vda5050: dict[str, Any] | None = None  # manufacturer, serial_number, interface_name
    factsheet: dict[str, Any] | None = None

    # The weakest battery decides (the H20 needs both). Kept with `batteries` (set them with
    # `set_batteries`): it is read for every robot on each dispatch pass and state report.
    battery_percent: float | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        self.set_batteries(self.batteries)

    def set_batteries(self, batteries: list[p.Battery]) -> None:
        self.batteries = batteries
        self.battery_percent = min([b.percent for b in batteries]) if batteries else None

    @property
    def floor(self) -> int | None:
        return self.pose.floor if self.pose else None

    @property
    def takes_work(self) -> bool:
        """Connected, in service and not paused, reporting a status that takes jobs, and
        carrying nothing."""
        return (
            self.connected
            and not self.paused
            and not self.out_of_service
            and self.status in AVAILABLE_STATUSES
            and self.payload is None
            and self.elevator is None
        )

    @classmethod
    def from_row(cls, row: RobotRow) -> RobotLive:
        return cls(
            id=row.id,
            name=row.name,
            ip=row.ip,
            status=RobotStatus(row.status)
            if row.status in RobotStatus.__members__
            else RobotStatus.unknown,
            batteries=[p.Battery.model_validate(b) for b in row.batteries or []],
            pose=p.Pose.model_validate(row.pose) if row.pose else None,
            phase=row.phase,
            map_version=row.map_version,
            charger=row.charger,
            last_seen=row.last_seen,
            payload=p.Payload.model_validate(row.payload) if row.payload else None,
            elevator=row.elevator,
            paused=row.paused,
            out_of_service=row.out_of_service,
            service_reason=row.service_reason,
            service_by=row.service_by,
            service_since=row.service_since,
            kind=row.kind or "labfleet",
            vda5050=row.vda5050,
            factsheet=row.factsheet,
        )

    def soft_row(self, current_job: int | None) -> dict[str, Any]:
        """The columns of its `robots` row that reports change."""
        return {
            "id": self.id,
            "ip": self.ip,
            "connected": self.connected,
            "status": self.status.value,
            "batteries": [b.model_dump() for b in self.batteries],
            "floor": self.floor,
            "pose": self.pose.model_dump() if self.pose else None,
            "current_job_id": current_job,
            "phase": self.phase,
            "map_version": self.map_version,
            "charger": self.charger,
            "last_seen": self.last_seen,
            "payload": self.payload.model_dump() if self.payload else None,
            "elevator": self.elevator,
        }

    def view_fields(self, current_job: int | None, elevator_lease: str | None) -> dict[str, Any]:
        """The fields of its `Robot` view, in the schema's order (one list for both views)."""
        return {
            "id": self.id,
            "name": self.name,
            "ip": self.ip,
            "connected": self.connected,
            "status": self.status,
            "batteries": self.batteries,
            "floor": self.floor,
            "pose": self.pose,
            "current_job": current_job,
            "phase": self.phase,
            "map_version": self.map_version,
            "elevator_lease": elevator_lease,
            "last_seen": self.last_seen,
            "charger": self.charger,
            "payload": self.payload,
            "elevator": self.elevator,
            "stargazer": self.stargazer,
            "paused": self.paused,
            "out_of_service": self.out_of_service,
            "service_reason": self.service_reason,
            "service_by": self.service_by,
            "service_since": self.service_since,
            "kind": self.kind,
            "vda5050": Vda5050Identity.model_validate(self.vda5050) if self.vda5050 else None,
            "factsheet": self.factsheet,
        }

    def view(self, current_job: int | None, elevator_lease: str | None) -> Robot:
        return Robot.model_construct(**self.view_fields(current_job, elevator_lease))

    def view_json(self, current_job: int | None, elevator_lease: str | None) -> str:
        """`view(...).model_dump_json()` in half the time (no model is built): every
        robot's view is rendered for the events stream up to ten times a second."""
        return to_json(self.view_fields(current_job, elevator_lease)).decode()


CLOSE_SILENT = 4408  # the robot sent nothing for `robot_heartbeat_timeout_s`


@dataclass(eq=False)
class Connection:
    """One robot's websocket: an outbox drained by its writer, unacked hard messages, and
    the newest state report not applied yet (telemetry is coalesced per robot here)."""

    robot_id: str
    ip: str | None
    token_hash: str | None = None  # of the token it authenticated with
    outbox: asyncio.Queue[str | None] = field(default_factory=asyncio.Queue)
    pending: dict[int, p.Message] = field(default_factory=dict)
    hello: p.Hello | None = None
    latest_state: p.State | None = None
    states_received: int = 0
    close_code: int = 1000
    close_reason: str = ""
    last_heard: float = field(default_factory=time.monotonic)  # any message, monotonic s

    def close(self, code: int = 1000, reason: str = "") -> None:
        """Close the websocket after what is queued, with `code` (4401: token revoked)."""
        self.close_code, self.close_reason = code, reason
        self.outbox.put_nowait(None)


class Roster:
    """Robots, their tokens and connections; soft state written in batches."""

    def __init__(self, store: Store) -> None:
        self.store = store
        self.live: dict[str, RobotLive] = {}
        self.connections: dict[str, Connection] = {}
        self._token_robot: dict[str, str] = {}  # sha256(token) -> robot id
        self.on_change: Callable[[RobotLive], None] = lambda robot: None

    def load(self, session: Session) -> None:
        for row in session.scalars(select(RobotRow)):
            self.live[row.id] = RobotLive.from_row(row)
            self._token_robot[row.token_hash] = row.id

    @staticmethod
    def read_tokens(session: Session) -> list[tuple[str, str, str]]:
        """(robot id, name, token hash) of every robot, as the database has them."""
        rows = session.execute(select(RobotRow.id, RobotRow.name, RobotRow.token_hash))
        return [(robot_id, name, token_hash) for robot_id, name, token_hash in rows]

    def take_tokens(self, rows: list[tuple[str, str, str]]) -> None:
        """Take tokens set outside the server (`labfleet robot token`); a connected robot
        whose token was rotated there is disconnected (4401)."""
        self._token_robot = {token_hash: robot_id for robot_id, _, token_hash in rows}
        current = {robot_id: token_hash for robot_id, _, token_hash in rows}
        for robot_id, conn in self.connections.items():
            if conn.token_hash is not None and current.get(robot_id) != conn.token_hash:
                conn.close(CLOSE_TOKEN_REVOKED, "robot token rotated")
        for robot_id, name, _ in rows:
            self.live.setdefault(robot_id, RobotLive(id=robot_id, name=name))

    def robot_for_token(self, token: str | None) -> str | None:
        """The robot this token belongs to (a dictionary lookup: no database, no wait)."""
        if not token:
            return None
        return self._token_robot.get(sha256_hex(token))

    def register(
        self,
        robot_id: str,
        name: str,
        charger: str | None,
        vda5050: dict[str, Any] | None = None,
    ) -> str:
        """Create robot `robot_id`, or rotate its token if it exists; returns the new token.

        With `vda5050` (its identity) the robot is of kind vda5050 (backend/vda5050)."""
        token = new_robot_token(robot_id)
        token_hash = sha256_hex(token)
        self._token_robot = {h: r for h, r in self._token_robot.items() if r != robot_id}
        self._token_robot[token_hash] = robot_id
        connected = self.connections.get(robot_id)
        if connected is not None:  # it spoke with the old token: that ends now
            connected.close(CLOSE_TOKEN_REVOKED, "robot token rotated")
        robot = self.live.get(robot_id)
        if robot is None:
            robot = self.live[robot_id] = RobotLive(id=robot_id, name=name or robot_id)
            robot.charger = charger
            robot.kind, robot.vda5050 = ("vda5050", vda5050) if vda5050 else ("labfleet", None)
            self.store.insert(
                ROBOTS,
                {
                    "id": robot_id,
                    "name": robot.name,
                    "token_hash": token_hash,
                    "charger": charger,
                    "batteries": [],
                    "created_at": datetime.now(UTC),
                    "kind": robot.kind,
                    "vda5050": vda5050,
                },
            )
        else:
            robot.name = name or robot.name
            robot.charger = charger or robot.charger
            if vda5050:
                robot.kind, robot.vda5050 = "vda5050", vda5050
            self.store.update(
                ROBOTS,
                {
                    "id": robot_id,
                    "name": robot.name,
                    "charger": robot.charger,
                    "token_hash": token_hash,
                    "kind": robot.kind,
                    "vda5050": robot.vda5050,
                },
            )
        self.on_change(robot)
        return token

    def take_factsheet(self, robot_id: str, factsheet: dict[str, Any]) -> None:
        """A VDA 5050 vehicle's factsheet (validated by the bridge), kept with the robot."""
        robot = self.live.get(robot_id)
        if robot is None or robot.factsheet == factsheet:
            return
        robot.factsheet = factsheet
        self.store.update(ROBOTS, {"id": robot_id, "factsheet": factsheet})
        self.on_change(robot)

    # ------------------------------------------------------------ connections

    def attach(self, conn: Connection) -> RobotLive:
        """`conn` is now the robot's connection (an older one is closed)."""
        old = self.connections.get(conn.robot_id)
        if old is not None and old is not conn:
            old.close()
        self.connections[conn.robot_id] = conn
        robot = self.live.setdefault(conn.robot_id, RobotLive(id=conn.robot_id, name=conn.robot_id))
        robot.connected = True
        robot.ip = conn.ip
        robot.disconnected_since = None
        robot.last_seen = datetime.now(UTC)
        self.touch(robot)
        return robot

    def detach(self, conn: Connection) -> RobotLive | None:
        """The connection closed; the robot, or None if a newer connection replaced it."""
        if self.connections.get(conn.robot_id) is not conn:
            return None
        del self.connections[conn.robot_id]
        robot = self.live[conn.robot_id]
        robot.connected = False
        robot.disconnected_since = time.monotonic()
        self.touch(robot)
        return robot

    def send(self, robot_id: str, message: p.Message) -> bool:
        """Queue `message` for the robot; hard ones are kept until it acknowledges them."""
        conn = self.connections.get(robot_id)
        if conn is None:
            return False
        if isinstance(message, p.HARD_TO_AGENT):
            conn.pending[message.seq] = message
        conn.outbox.put_nowait(p.dump(message))
        return True

    def send_all(self, message: p.Message) -> None:
        for robot_id in list(self.connections):
            self.send(robot_id, message)

    # ------------------------------------------------------------ operators' commands

    def set_paused(self, robot: RobotLive, paused: bool) -> None:
        """Record an operator's pause or resume (written at once: it outlives a restart)."""
        robot.paused = paused
        self.store.update(ROBOTS, {"id": robot.id, "paused": paused})
        self.touch(robot)

    def set_service(self, robot: RobotLive, reason: str | None, by: str) -> None:
        """Take the robot out of service for `reason`, or back in (None); written at once."""
        robot.out_of_service = reason is not None
        robot.service_reason = reason
        robot.service_by = by if reason is not None else None
        robot.service_since = datetime.now(UTC) if reason is not None else None
        self.store.update(
            ROBOTS,
            {
                "id": robot.id,
                "out_of_service": robot.out_of_service,
                "service_reason": robot.service_reason,
                "service_by": robot.service_by,
                "service_since": robot.service_since,
            },
        )
        self.touch(robot)

    # ------------------------------------------------------------ soft state

    def apply_state(self, robot: RobotLive, state: p.State) -> None:
        """Take a state report (the agent is the authority on its own status)."""
        robot.status = RobotStatus(state.status)
        robot.pose = state.pose or robot.pose
        if state.batteries:
            robot.set_batteries(state.batteries)
        robot.phase = state.phase
        if state.map_version is not None:
            robot.map_version = state.map_version
        robot.charger = state.charger or robot.charger
        robot.elevator = state.elevator
        robot.stargazer = state.stargazer
        if state.payload is None:
            robot.payload = None
        elif robot.payload is None:
            robot.payload = state.payload
        elif state.payload.job_id is not None:
            # A restarted agent reports an unknown plate; keep what the fleet knows of it.
            robot.payload = state.payload
        robot.last_seen = datetime.now(UTC)
        self.touch(robot)

    def touch(self, robot: RobotLive) -> None:
        robot.dirty = True
        self.on_change(robot)

    def flush(self, current_job: Callable[[str], int | None], part: int, parts: int) -> int:
        """Record the soft state of the changed robots of part `part` of `parts` (the
        robots in turn); how many."""
        dirty = [
            robot for n, robot in enumerate(self.live.values()) if robot.dirty and n % parts == part
        ]
        for robot in dirty:
            robot.dirty = False
            self.store.update(ROBOTS, robot.soft_row(current_job(robot.id)))
        return len(dirty)
