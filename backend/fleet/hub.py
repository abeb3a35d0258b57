"""The fleet hub: the single owner of all fleet-state changes.

Every change to robots, jobs, leases and the current map runs as a command on one asyncio
task (`call` / `post`), so there are no races between robot websockets, REST handlers and
the periodic tick. Hard state (assignments, job events) is written to the database in a
transaction before it is acknowledged or sent; soft state (poses, batteries) lives in
`RobotLive` and is written in batches by the tick.
"""

from __future__ import annotations

import asyncio
import contextlib
import inspect
import itertools
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from functools import singledispatchmethod
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, selectinload, sessionmaker

from backend.db.models import AlertRow, JobEventRow, JobRow, MapVersionRow, RobotRow
from backend.fleet.bus import EventBus
from backend.fleet.dispatcher import Candidate, Dispatcher, WaitingJob
from backend.fleet.leases import Grant, LeaseScheduler, Queued
from backend.fleet.live import RobotLive
from backend.schemas.admin import Alert, Elevator
from backend.schemas.job import Job, JobCreate
from backend.schemas.robot import Robot
from backend.security import new_robot_token, sha256_hex
from backend.settings import Settings
from backend.states import ACTIVE_ON_ROBOT, JobStatus, RobotStatus
from maps.index import BuildingIndex
from maps.model import Building
from robot_agent import protocol as p

log = logging.getLogger(__name__)

# What a robot's job event does to the job (accepted/started -> running, ...).
EVENT_STATUS: dict[str, JobStatus] = {
    "accepted": JobStatus.running,
    "started": JobStatus.running,
    "phase": JobStatus.running,
    "finished": JobStatus.completed,
    "failed": JobStatus.failed,
    "cancelled": JobStatus.cancelled,
}


def job_alert_message(job_id: int, what: str, reason: str | None, detail: str | None) -> str:
    """`job 7 failed (arm_failure): gripper fault`: the reason and the detail, each said once.

    Robots' details often repeat the reason as a prefix (`arm_failure: gripper fault`).
    """
    reason = (reason or "").strip()
    detail = (detail or "").strip()
    if reason and detail.startswith(reason):
        detail = detail[len(reason) :].lstrip(" :-").strip()
    head = f"job {job_id} {what}" + (f" ({reason})" if reason else "")
    return f"{head}: {detail}" if detail else head


class JobRejected(ValueError):
    """A job request names something that cannot be transported; `field` is at fault."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(message)
        self.field = field
        self.message = message


class NotFound(LookupError):
    pass


class Conflict(RuntimeError):
    pass


@dataclass
class CurrentMap:
    version: int
    building: Building
    index: BuildingIndex
    as_dict: dict[str, Any]

    @classmethod
    def of(cls, version: int, building: Building) -> CurrentMap:
        return cls(version, building, BuildingIndex(building), building.model_dump(mode="json"))


@dataclass
class Connection:
    """One robot's websocket: an outbox drained by its writer task, and unacked messages."""

    robot_id: str
    ip: str | None
    outbox: asyncio.Queue[str | None] = field(default_factory=asyncio.Queue)
    pending: dict[int, p.AssignJob | p.CancelJob] = field(default_factory=dict)
    hello: p.Hello | None = None

    def close(self) -> None:
        self.outbox.put_nowait(None)


class FleetHub:
    """Owns robots' live state, the job lifecycle, leases and the current map."""

    def __init__(
        self,
        settings: Settings,
        sessions: sessionmaker[Session],
        bus: EventBus,
        dispatcher: Dispatcher,
        leases: LeaseScheduler,
    ) -> None:
        self.settings = settings
        self.sessions = sessions
        self.bus = bus
        self.dispatcher = dispatcher
        self.leases = leases
        self.robots: dict[str, RobotLive] = {}
        self.connections: dict[str, Connection] = {}
        self.map: CurrentMap | None = None
        self._inbox: asyncio.Queue[tuple[Callable[..., Any], tuple[Any, ...], asyncio.Future[Any]]]
        self._inbox = asyncio.Queue()
        self._seq = itertools.count(int(time.time() * 1000))  # increasing across restarts
        self._tasks: list[asyncio.Task[None]] = []
        self._last_dispatch = 0.0

    # ------------------------------------------------------------ owner task

    async def start(self) -> None:
        """Load robots and the current map from the database and start the owner task."""
        self._load()
        self._tasks = [
            asyncio.create_task(self._run(), name="fleet-hub"),
            asyncio.create_task(self._tick_loop(), name="fleet-tick"),
        ]
        await self.call(self.dispatch)

    async def stop(self) -> None:
        for conn in list(self.connections.values()):
            conn.close()
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await task
        self._tasks = []
        self._flush_robots()

    async def call(self, fn: Callable[..., Any], *args: Any) -> Any:
        """Run `fn(*args)` on the owner task and return its result (or raise its error)."""
        future: asyncio.Future[Any] = asyncio.get_running_loop().create_future()
        self._inbox.put_nowait((fn, args, future))
        return await future

    def post(self, fn: Callable[..., Any], *args: Any) -> None:
        """Queue `fn(*args)` on the owner task without waiting for it."""
        future: asyncio.Future[Any] = asyncio.get_running_loop().create_future()
        future.add_done_callback(_log_failure)
        self._inbox.put_nowait((fn, args, future))

    async def _run(self) -> None:
        while True:
            fn, args, future = await self._inbox.get()
            try:
                result = fn(*args)
                if inspect.isawaitable(result):
                    result = await result
            except Exception as exc:
                if not future.done():
                    future.set_exception(exc)
            else:
                if not future.done():
                    future.set_result(result)

    async def _tick_loop(self) -> None:
        while True:
            await asyncio.sleep(self.settings.state_flush_interval_s)
            self.post(self.tick)

    def tick(self) -> None:
        """Periodic work: batch-write soft state, expire leases, time out disconnects."""
        now = time.monotonic()
        self._flush_robots()
        expired, grants = self.leases.expire(now)
        for lease in expired:
            log.warning("lease of %s on %s expired", lease.robot_id, lease.elevator_id)
        self._send_grants(grants)
        if expired:
            self._publish_elevators()
        self._fail_disconnected(now)
        if now - self._last_dispatch >= self.settings.dispatch_interval_s:
            self.dispatch()

    # ------------------------------------------------------------ loading and views

    def _load(self) -> None:
        with self.sessions() as session:
            for row in session.scalars(select(RobotRow)):
                self.robots[row.id] = RobotLive.from_row(row)
            now = time.monotonic()
            for job in session.scalars(
                select(JobRow).where(JobRow.status.in_([s.value for s in ACTIVE_ON_ROBOT]))
            ):
                robot = self.robots.get(job.robot_id or "")
                if robot is not None:
                    robot.active_job = job.id
                    robot.disconnected_since = now  # its agent must reconnect in time
            latest = session.scalar(select(MapVersionRow).order_by(MapVersionRow.version.desc()))
            if latest is not None:
                self.map = CurrentMap.of(latest.version, Building.model_validate(latest.building))
            for robot in self.robots.values():
                if robot.connected:
                    robot.connected = False
                    robot.dirty = True

    def robot_view(self, robot_id: str) -> Robot:
        robot = self.robots.get(robot_id)
        if robot is None:
            raise NotFound(robot_id)
        return robot.view(self.leases.holder_of(robot_id))

    def robot_views(self) -> list[Robot]:
        return [self.robot_view(rid) for rid in sorted(self.robots)]

    def elevator_views(self) -> list[Elevator]:
        ids = [e.id for e in self.map.building.elevators] if self.map else []
        cars = self.leases.cars()
        ids += [eid for eid in cars if eid not in ids]
        views = []
        for eid in ids:
            car = cars.get(eid)
            lease = car.lease if car else None
            views.append(
                Elevator(
                    id=eid,
                    holder=lease.holder if lease else None,
                    job_id=lease.job_id if lease else None,
                    since=lease.since if lease else None,
                    queue=[robot_id for robot_id, _ in car.queue] if car else [],
                )
            )
        return views

    def snapshot(self) -> dict[str, Any]:
        """What an events subscriber gets first (docs/api.md)."""
        with self.sessions() as session:
            active = session.scalars(
                select(JobRow)
                .where(JobRow.status.not_in([s.value for s in JobStatus if s.ended]))
                .options(selectinload(JobRow.events))
            ).all()
            recent = session.scalars(
                select(JobRow)
                .where(JobRow.status.in_([s.value for s in JobStatus if s.ended]))
                .order_by(JobRow.updated_at.desc())
                .limit(50)
                .options(selectinload(JobRow.events))
            ).all()
            alerts = session.scalars(
                select(AlertRow).where(AlertRow.acknowledged_at.is_(None)).order_by(AlertRow.id)
            ).all()
            return {
                "type": "snapshot",
                "robots": [r.model_dump(mode="json") for r in self.robot_views()],
                "jobs": [_job(j).model_dump(mode="json") for j in [*active, *recent]],
                "alerts": [Alert.model_validate(a).model_dump(mode="json") for a in alerts],
                "elevators": [e.model_dump(mode="json") for e in self.elevator_views()],
                "map_version": self.map.version if self.map else None,
            }

    # ------------------------------------------------------------ publishing

    def _publish_robot(self, robot_id: str) -> None:
        self.bus.publish(
            {"type": "robot", "robot": self.robot_view(robot_id).model_dump(mode="json")}
        )

    def _publish_job(self, job: JobRow) -> None:
        self.bus.publish({"type": "job", "job": _job(job).model_dump(mode="json")})

    def _publish_alert(self, alert: AlertRow) -> None:
        self.bus.publish(
            {"type": "alert", "alert": Alert.model_validate(alert).model_dump(mode="json")}
        )

    def _publish_elevators(self) -> None:
        for elevator in self.elevator_views():
            self.bus.publish({"type": "elevator", "elevator": elevator.model_dump(mode="json")})

    # ------------------------------------------------------------ sending to robots

    def _next_seq(self) -> int:
        return next(self._seq)

    def _send(self, robot_id: str, message: p.Message) -> bool:
        conn = self.connections.get(robot_id)
        if conn is None:
            return False
        if isinstance(message, p.AssignJob | p.CancelJob):
            conn.pending[message.seq] = message
        conn.outbox.put_nowait(p.dump(message))
        return True

    def _assign_message(self, job: JobRow) -> p.AssignJob:
        return p.AssignJob(
            seq=self._next_seq(),
            job_id=job.id,
            order_id=f"job-{job.id}",
            source=job.source,
            destination=job.destination,
            map_version=job.map_version or 0,
            priority=job.priority,
        )

    def _send_grants(self, grants: list[Grant]) -> None:
        for grant in grants:
            self._send(
                grant.robot_id,
                p.LeaseGranted(
                    seq=self._next_seq(), elevator_id=grant.elevator_id, job_id=grant.job_id
                ),
            )

    # ------------------------------------------------------------ robots

    def create_robot(self, robot_id: str, name: str, charger: str | None) -> tuple[Robot, str]:
        """Create robot `robot_id`, or rotate its token if it exists; returns the new token."""
        token = new_robot_token(robot_id)
        with self.sessions.begin() as session:
            upsert_robot_token(session, robot_id, token, name=name, charger=charger)
        robot = self.robots.setdefault(robot_id, RobotLive(id=robot_id))
        robot.name = name or robot.name
        robot.charger = charger or robot.charger
        self._publish_robot(robot_id)
        return self.robot_view(robot_id), token

    def robot_connected(self, conn: Connection, hello: p.Hello) -> None:
        """Register a robot that said hello; send welcome, the map, and what it missed."""
        old = self.connections.get(conn.robot_id)
        if old is not None and old is not conn:
            old.close()
        self.connections[conn.robot_id] = conn
        conn.hello = hello
        robot = self.robots.get(conn.robot_id)
        if robot is None:  # created by the CLI while the server ran
            with self.sessions() as session:
                row = session.get(RobotRow, conn.robot_id)
                robot = RobotLive.from_row(row) if row else RobotLive(id=conn.robot_id)
            self.robots[conn.robot_id] = robot
        robot.connected = True
        robot.ip = conn.ip
        robot.disconnected_since = None
        robot.last_seen = datetime.now(UTC)
        robot.map_version = (
            hello.map_version if hello.map_version is not None else robot.map_version
        )
        robot.dirty = True
        self._send(conn.robot_id, p.Welcome(seq=self._next_seq(), robot_id=conn.robot_id))
        if self.map is not None:
            self._send(conn.robot_id, self._map_message())
        self._reconcile(conn.robot_id, hello)
        self._publish_robot(conn.robot_id)
        self.dispatch()

    def _reconcile(self, robot_id: str, hello: p.Hello) -> None:
        """Match the robot's `active_jobs` with the jobs the server thinks it has."""
        listed = set(hello.active_jobs)
        robot = self.robots[robot_id]
        with self.sessions.begin() as session:
            jobs = session.scalars(
                select(JobRow)
                .where(JobRow.robot_id == robot_id)
                .where(JobRow.status.in_([s.value for s in ACTIVE_ON_ROBOT]))
                .options(selectinload(JobRow.events))
            ).all()
            changed: list[JobRow] = []
            alerts: list[AlertRow] = []
            for job in jobs:
                if job.id in listed:
                    job.assign_acked = True
                    self._add_event(session, job, "reconnected", detail="robot reconnected")
                    changed.append(job)
                elif job.status == JobStatus.assigned and not job.assign_acked:
                    continue  # never reached the robot: retransmit below
                else:
                    self._transition(job, JobStatus.failed, reason="lost")
                    self._add_event(
                        session, job, "failed", reason="lost", detail="robot no longer has the job"
                    )
                    alerts.append(
                        self._failure_alert(
                            session,
                            job,
                            "job_failed",
                            job_alert_message(
                                job.id, "failed", "lost", f"robot {robot_id} no longer has it"
                            ),
                            robot_id,
                        )
                    )
                    changed.append(job)
            session.flush()
            resend = [j for j in jobs if j.status == JobStatus.assigned and not j.assign_acked]
            cancels = [j for j in jobs if j.cancel_requested and not JobStatus(j.status).ended]
            known = {j.id for j in jobs}
            strays = sorted(listed - known)
        for job in resend:
            self._send(robot_id, self._assign_message(job))
        for job in cancels:
            self._send(
                robot_id, p.CancelJob(seq=self._next_seq(), job_id=job.id, reason="cancelled")
            )
        for job_id in strays:
            self._send(
                robot_id,
                p.CancelJob(
                    seq=self._next_seq(), job_id=job_id, reason="job is not active on the server"
                ),
            )
        still = [j for j in jobs if not JobStatus(j.status).ended]
        robot.active_job = still[0].id if still else None
        for job in changed:
            if JobStatus(job.status).ended:
                self._job_ended(job)
            self._publish_job(job)
        for alert in alerts:
            self._publish_alert(alert)

    def robot_disconnected(self, conn: Connection) -> None:
        """The robot's websocket closed: release its leases, flag its job, start the clock."""
        if self.connections.get(conn.robot_id) is not conn:
            return  # replaced by a newer connection
        del self.connections[conn.robot_id]
        robot = self.robots[conn.robot_id]
        robot.connected = False
        robot.disconnected_since = time.monotonic()
        robot.dirty = True
        grants = self.leases.free_robot(conn.robot_id, time.monotonic())
        self._send_grants(grants)
        self._publish_elevators()
        if robot.active_job is not None:
            with self.sessions.begin() as session:
                job = session.get(JobRow, robot.active_job, options=[selectinload(JobRow.events)])
                if job is not None and not JobStatus(job.status).ended:
                    wait = self.settings.robot_disconnect_timeout_s
                    self._add_event(
                        session,
                        job,
                        "disconnected",
                        detail=f"robot disconnected; waiting {wait:g} s for it",
                    )
            if job is not None:
                self._publish_job(job)
        self._publish_robot(conn.robot_id)

    def _fail_disconnected(self, now: float) -> None:
        timeout = self.settings.robot_disconnect_timeout_s
        for robot in self.robots.values():
            if robot.connected or robot.active_job is None or robot.disconnected_since is None:
                continue
            if now - robot.disconnected_since < timeout:
                continue
            with self.sessions.begin() as session:
                job = session.get(JobRow, robot.active_job, options=[selectinload(JobRow.events)])
                alert = None
                if job is not None and not JobStatus(job.status).ended:
                    self._transition(job, JobStatus.failed, reason="robot_disconnected")
                    self._add_event(
                        session,
                        job,
                        "failed",
                        reason="robot_disconnected",
                        detail=f"robot {robot.id} did not reconnect within {timeout:g} s",
                    )
                    alert = self._failure_alert(
                        session,
                        job,
                        "robot_disconnected",
                        f"robot {robot.id} disconnected; job {job.id} failed",
                        robot.id,
                    )
            robot.active_job = None
            robot.dirty = True
            if job is not None:
                self._job_ended(job)
                self._publish_job(job)
            if alert is not None:
                self._publish_alert(alert)
            self._publish_robot(robot.id)

    # ------------------------------------------------------------ messages from robots

    @singledispatchmethod
    def on_message(self, message: p.Message, conn: Connection) -> None:
        """Handle one parsed message of a connected robot (dispatch by class)."""
        self._send(
            conn.robot_id,
            p.ErrorReply(
                seq=self._next_seq(),
                code="unexpected",
                message=f"unexpected {type(message).__name__}",
                ref_seq=message.seq,
            ),
        )

    @on_message.register
    def _on_state(self, message: p.State, conn: Connection) -> None:
        robot = self.robots[conn.robot_id]
        was_available = robot.status in {RobotStatus.idle, RobotStatus.charging}
        new_status = RobotStatus(message.status)
        if not robot.status.can_become(new_status) and robot.status != new_status:
            log.info("robot %s: %s -> %s", robot.id, robot.status, new_status)
        robot.status = new_status
        robot.pose = message.pose or robot.pose
        robot.batteries = message.batteries or robot.batteries
        robot.phase = message.phase
        robot.map_version = (
            message.map_version if message.map_version is not None else robot.map_version
        )
        robot.charger = message.charger or robot.charger
        robot.last_seen = datetime.now(UTC)
        robot.dirty = True
        self._check_battery(robot)
        self._publish_robot(robot.id)
        if not was_available and new_status in {RobotStatus.idle, RobotStatus.charging}:
            self.dispatch()

    @on_message.register
    def _on_job_event(self, message: p.JobEvent, conn: Connection) -> None:
        with self.sessions.begin() as session:
            job = session.get(JobRow, message.job_id, options=[selectinload(JobRow.events)])
            if job is None or job.robot_id != conn.robot_id:
                self._send(
                    conn.robot_id,
                    p.ErrorReply(
                        seq=self._next_seq(),
                        code="unknown_job",
                        message=f"job {message.job_id} is not assigned to {conn.robot_id}",
                        ref_seq=message.seq,
                    ),
                )
                return
            duplicate = session.scalar(
                select(JobEventRow.id).where(
                    JobEventRow.job_id == job.id, JobEventRow.robot_event_seq == message.event_seq
                )
            )
            if duplicate is not None:
                self._send(conn.robot_id, p.Ack(seq=self._next_seq(), ack_seq=message.seq))
                return
            self._add_event(
                session,
                job,
                message.kind,
                phase=message.phase,
                reason=message.reason,
                detail=message.detail,
                robot_event_seq=message.event_seq,
                robot_id=conn.robot_id,
            )
            alert = self._apply_event(session, job, message, conn.robot_id)
        self._send(conn.robot_id, p.Ack(seq=self._next_seq(), ack_seq=message.seq))
        if JobStatus(job.status).ended:
            self._job_ended(job)
        self._publish_job(job)
        if alert is not None:
            self._publish_alert(alert)
        self._publish_robot(conn.robot_id)
        if JobStatus(job.status).ended:
            self.dispatch()

    def _apply_event(
        self, session: Session, job: JobRow, message: p.JobEvent, robot_id: str
    ) -> AlertRow | None:
        """Update the job's status and phase from one robot event; an alert if one is due."""
        if message.kind in {"accepted", "started", "phase"}:
            job.assign_acked = True
        if message.phase is not None:
            job.phase = message.phase
        if message.kind == "problem":
            job.reason = message.reason or job.reason
            # Raised at once; if the job then fails, `_failure_alert` turns it into the one
            # failure alert, so it stays a problem alert only when the job carries on.
            return self._alert(
                session,
                "job_problem",
                job_alert_message(job.id, "problem", message.reason, message.detail),
                robot_id,
                job.id,
            )
        target = EVENT_STATUS.get(message.kind)
        if target is None or JobStatus(job.status) == target:
            return None
        if not JobStatus(job.status).can_become(target):
            log.info("job %s: ignoring %s in status %s", job.id, message.kind, job.status)
            return None
        reason = message.reason or ("cancelled" if target == JobStatus.cancelled else None)
        if target == JobStatus.failed:
            reason = reason or "failed"
        self._transition(job, target, reason=reason)
        if target == JobStatus.failed:
            detail = message.detail or next(
                (
                    e.detail
                    for e in reversed(job.events)
                    if e.kind == "problem" and e.reason == reason
                ),
                "",
            )
            return self._failure_alert(
                session,
                job,
                "job_failed",
                job_alert_message(job.id, "failed", reason, detail),
                robot_id,
            )
        return None

    @on_message.register
    def _on_ack(self, message: p.Ack, conn: Connection) -> None:
        acked = conn.pending.pop(message.ack_seq, None)
        if isinstance(acked, p.AssignJob):
            with self.sessions.begin() as session:
                job = session.get(JobRow, acked.job_id)
                if job is not None and job.robot_id == conn.robot_id:
                    job.assign_acked = True

    @on_message.register
    def _on_map_ack(self, message: p.MapAck, conn: Connection) -> None:
        robot = self.robots[conn.robot_id]
        robot.map_version = message.map_version
        robot.dirty = True
        self._publish_robot(robot.id)

    @on_message.register
    def _on_lease_request(self, message: p.LeaseRequest, conn: Connection) -> None:
        result = self.leases.claim(
            message.elevator_id, conn.robot_id, message.job_id, time.monotonic()
        )
        if isinstance(result, Queued):
            reply: p.Message = p.LeaseQueued(
                seq=self._next_seq(), elevator_id=result.elevator_id, position=result.position
            )
        else:
            reply = p.LeaseGranted(
                seq=self._next_seq(), elevator_id=result.elevator_id, job_id=result.job_id
            )
        self._send(conn.robot_id, reply)
        self._publish_elevators()
        self._publish_robot(conn.robot_id)

    @on_message.register
    def _on_lease_release(self, message: p.LeaseRelease, conn: Connection) -> None:
        grants = self.leases.free(message.elevator_id, conn.robot_id, time.monotonic())
        self._send_grants(grants)
        self._publish_elevators()
        self._publish_robot(conn.robot_id)
        for grant in grants:
            self._publish_robot(grant.robot_id)

    @on_message.register
    def _on_error(self, message: p.ErrorReply, conn: Connection) -> None:
        log.warning(
            "robot %s refused message %s: %s %s",
            conn.robot_id,
            message.ref_seq,
            message.code,
            message.message,
        )
        refused = conn.pending.pop(message.ref_seq, None) if message.ref_seq else None
        if isinstance(refused, p.AssignJob):
            self._withdraw(refused.job_id, conn.robot_id, f"{message.code}: {message.message}")

    def _withdraw(self, job_id: int, robot_id: str, why: str) -> None:
        """The robot refused an assignment: the job goes back to the queue, not lost."""
        with self.sessions.begin() as session:
            job = session.get(JobRow, job_id, options=[selectinload(JobRow.events)])
            if job is None or job.robot_id != robot_id or job.status != JobStatus.assigned:
                return
            self._transition(job, JobStatus.queued)
            job.robot_id = None
            self._add_event(session, job, "withdrawn", detail=f"{robot_id} refused it ({why})")
        robot = self.robots.get(robot_id)
        if robot is not None:
            if robot.active_job == job_id:
                robot.active_job = None
            # Not available again until its next state report says so.
            robot.status = RobotStatus.unknown
            robot.dirty = True
            self._publish_robot(robot_id)
        self._publish_job(job)
        self.dispatch()

    @on_message.register
    def _on_hello(self, message: p.Hello, conn: Connection) -> None:
        self._send(
            conn.robot_id,
            p.ErrorReply(
                seq=self._next_seq(),
                code="unexpected",
                message="hello was already received",
                ref_seq=message.seq,
            ),
        )

    def _check_battery(self, robot: RobotLive) -> None:
        percent = robot.battery_percent
        if percent is None:
            return
        low = percent < self.settings.min_battery_percent
        if low and not robot.battery_alerted:
            robot.battery_alerted = True
            with self.sessions.begin() as session:
                alert = self._alert(
                    session,
                    "battery_low",
                    f"robot {robot.id} battery at {percent:.0f} %",
                    robot.id,
                    None,
                )
            self._publish_alert(alert)
        elif not low and percent >= self.settings.min_battery_percent + 5:
            robot.battery_alerted = False

    # ------------------------------------------------------------ jobs

    def create_job(
        self, spec: JobCreate, created_by: str, idempotency_key: str | None
    ) -> tuple[Job, bool]:
        """Queue a new job (or return the one made with the same key); (job, created)."""
        if idempotency_key:
            existing = self._job_by_key(idempotency_key)
            if existing is not None:
                return existing, False
        source_floor, destination_floor = self._check_stations(spec)
        floors = list(dict.fromkeys([source_floor, destination_floor]))
        try:
            with self.sessions.begin() as session:
                job = JobRow(
                    source=spec.source,
                    destination=spec.destination,
                    source_floor=source_floor,
                    destination_floor=destination_floor,
                    floors=floors,
                    priority=spec.priority,
                    external_ref=spec.external_ref,
                    note=spec.note,
                    idempotency_key=idempotency_key or None,
                    status=JobStatus.queued.value,
                    created_by=created_by,
                    events=[],
                )
                session.add(job)
                session.flush()
                self._add_event(session, job, "created", detail=f"by {created_by}")
        except IntegrityError:
            existing = self._job_by_key(idempotency_key or "")
            if existing is None:
                raise
            return existing, False
        self._publish_job(job)
        self.dispatch()
        return self.job(job.id), True

    def _job_by_key(self, key: str) -> Job | None:
        with self.sessions() as session:
            row = session.scalar(
                select(JobRow)
                .where(JobRow.idempotency_key == key)
                .options(selectinload(JobRow.events))
            )
            return _job(row) if row else None

    def _check_stations(self, spec: JobCreate) -> tuple[int, int]:
        if self.map is None:
            raise JobRejected("source", "no map is loaded")
        source = self.map.index.station(spec.source)
        if source is None:
            raise JobRejected("source", f"unknown station {spec.source!r}")
        if source[1].kind not in {"lab", "grasp"}:
            raise JobRejected(
                "source",
                f"station {spec.source!r} is a {source[1].kind} station, not a grasp station",
            )
        destination = self.map.index.station(spec.destination)
        if destination is None:
            raise JobRejected("destination", f"unknown station {spec.destination!r}")
        if destination[1].kind not in {"lab", "place"}:
            raise JobRejected(
                "destination",
                f"station {spec.destination!r} is a {destination[1].kind} station, "
                "not a place station",
            )
        if spec.source == spec.destination:
            raise JobRejected("destination", "destination must differ from source")
        return source[0], destination[0]

    def job(self, job_id: int) -> Job:
        with self.sessions() as session:
            row = session.get(JobRow, job_id, options=[selectinload(JobRow.events)])
            if row is None:
                raise NotFound(job_id)
            return _job(row)

    def cancel_job(self, job_id: int, by: str) -> Job:
        """Cancel a queued job at once; ask the robot to stop an assigned or running one."""
        with self.sessions.begin() as session:
            job = session.get(JobRow, job_id, options=[selectinload(JobRow.events)])
            if job is None:
                raise NotFound(job_id)
            status = JobStatus(job.status)
            if status.ended:
                raise Conflict(f"job {job_id} already {job.status}")
            robot_has_it = job.robot_id in self.connections or job.assign_acked
            if status == JobStatus.queued or (status == JobStatus.assigned and not robot_has_it):
                self._transition(job, JobStatus.cancelled, reason="cancelled")
                self._add_event(session, job, "cancelled", reason="cancelled", detail=f"by {by}")
            else:
                job.cancel_requested = True
                self._add_event(session, job, "cancel_requested", detail=f"by {by}")
        if JobStatus(job.status).ended:
            self._job_ended(job)
        elif job.robot_id:
            self._send(
                job.robot_id,
                p.CancelJob(seq=self._next_seq(), job_id=job.id, reason=f"cancelled by {by}"),
            )
        self._publish_job(job)
        return _job(job)

    def _job_ended(self, job: JobRow) -> None:
        """Free what a finished, failed or cancelled job held."""
        grants = self.leases.free_job(job.id, time.monotonic())
        self._send_grants(grants)
        if grants or self.leases.cars():
            self._publish_elevators()
        robot = self.robots.get(job.robot_id or "")
        if robot is not None and robot.active_job == job.id:
            robot.active_job = None
            robot.dirty = True
            self._publish_robot(robot.id)

    def dispatch(self) -> None:
        """Place waiting jobs on available robots (the dispatcher decides, the hub applies)."""
        self._last_dispatch = time.monotonic()
        if self.map is None:
            return
        with self.sessions.begin() as session:
            queued = session.scalars(
                select(JobRow).where(JobRow.status == JobStatus.queued.value)
            ).all()
            if not queued:
                return
            busy = set(
                session.scalars(
                    select(JobRow.robot_id).where(
                        JobRow.status.in_([s.value for s in ACTIVE_ON_ROBOT])
                    )
                )
            )
            candidates = [
                Candidate(
                    id=r.id,
                    connected=r.connected,
                    status=r.status,
                    battery_percent=r.battery_percent,
                    busy=r.id in busy or r.active_job is not None,
                )
                for r in self.robots.values()
            ]
            waiting = [WaitingJob(j.id, j.priority, j.created_at) for j in queued]
            assignments = self.dispatcher.dispatch(waiting, candidates)
            by_id = {j.id: j for j in queued}
            assigned: list[JobRow] = []
            for assignment in assignments:
                job = by_id[assignment.job_id]
                self._transition(job, JobStatus.assigned)
                job.robot_id = assignment.robot_id
                job.map_version = self.map.version
                job.assign_acked = False
                robot = self.robots[assignment.robot_id]
                self._add_event(
                    session,
                    job,
                    "assigned",
                    robot_id=robot.id,
                    detail=f"to {robot.id} at {robot.battery_percent:.0f} % battery, "
                    f"map v{self.map.version}",
                )
                robot.active_job = job.id
                robot.dirty = True
                assigned.append(job)
            session.flush()
            for job in assigned:
                session.refresh(job, ["events"])
        for job in assigned:
            self._send(job.robot_id or "", self._assign_message(job))
            self._publish_job(job)
            self._publish_robot(job.robot_id or "")

    # ------------------------------------------------------------ map

    def _map_message(self) -> p.MapUpdate:
        assert self.map is not None
        return p.MapUpdate(
            seq=self._next_seq(), map_version=self.map.version, building=self.map.as_dict
        )

    def save_map(self, building: Building, note: str, by: str) -> MapVersionRow:
        """Store `building` (already validated) as the next version and push it to robots."""
        with self.sessions.begin() as session:
            latest = session.scalar(select(func.max(MapVersionRow.version))) or 0
            row = MapVersionRow(
                version=latest + 1,
                building=building.model_dump(mode="json"),
                created_by=by,
                note=note,
            )
            session.add(row)
        self.map = CurrentMap.of(row.version, building)
        for robot_id in list(self.connections):
            self._send(robot_id, self._map_message())
        self.bus.publish({"type": "map", "version": row.version})
        self._publish_elevators()
        return row

    # ------------------------------------------------------------ alerts

    def acknowledge_alert(self, alert_id: int, by: str) -> Alert:
        with self.sessions.begin() as session:
            alert = session.get(AlertRow, alert_id)
            if alert is None:
                raise NotFound(alert_id)
            if alert.acknowledged_at is None:
                alert.acknowledged_at = datetime.now(UTC)
                alert.acknowledged_by = by
        self._publish_alert(alert)
        return Alert.model_validate(alert)

    # ------------------------------------------------------------ helpers

    @staticmethod
    def _transition(job: JobRow, new: JobStatus, reason: str | None = None) -> None:
        current = JobStatus(job.status)
        if not current.can_become(new):
            raise Conflict(f"job {job.id}: {current} cannot become {new}")
        job.status = new.value
        job.updated_at = datetime.now(UTC)
        if reason is not None:
            job.reason = reason

    @staticmethod
    def _add_event(
        session: Session,
        job: JobRow,
        kind: str,
        *,
        phase: str | None = None,
        reason: str | None = None,
        detail: str = "",
        robot_event_seq: int | None = None,
        robot_id: str | None = None,
    ) -> JobEventRow:
        seq = max((e.seq for e in job.events), default=0) + 1
        event = JobEventRow(
            seq=seq,
            robot_event_seq=robot_event_seq,
            robot_id=robot_id or job.robot_id,
            kind=kind,
            phase=phase,
            reason=reason,
            detail=detail,
            ts=datetime.now(UTC),
        )
        job.events.append(event)
        job.updated_at = event.ts
        return event

    def _failure_alert(
        self, session: Session, job: JobRow, kind: str, message: str, robot_id: str | None
    ) -> AlertRow:
        """The one alert of a job's failure.

        A robot reports a problem (`job_problem` alert) and, after driving home, `failed`: the
        earliest still unacknowledged problem alert of the job becomes the failure alert (same
        id and time, so browsers replace it) instead of a second alert about the same failure.
        """
        problem = session.scalars(
            select(AlertRow)
            .where(AlertRow.job_id == job.id)
            .where(AlertRow.kind == "job_problem")
            .where(AlertRow.acknowledged_at.is_(None))
            .order_by(AlertRow.id)
            .limit(1)
        ).first()
        if problem is None:
            return self._alert(session, kind, message, robot_id, job.id)
        problem.kind = kind
        problem.message = message
        problem.robot_id = robot_id or problem.robot_id
        session.flush()
        return problem

    @staticmethod
    def _alert(
        session: Session, kind: str, message: str, robot_id: str | None, job_id: int | None
    ) -> AlertRow:
        alert = AlertRow(
            kind=kind,
            message=message,
            robot_id=robot_id,
            job_id=job_id,
            created_at=datetime.now(UTC),
        )
        session.add(alert)
        session.flush()
        return alert

    def _flush_robots(self) -> None:
        dirty = [r for r in self.robots.values() if r.dirty]
        if not dirty:
            return
        with self.sessions.begin() as session:
            for robot in dirty:
                row = session.get(RobotRow, robot.id)
                if row is not None:
                    robot.write_to(row)
                robot.dirty = False


def upsert_robot_token(
    session: Session, robot_id: str, token: str, *, name: str = "", charger: str | None = None
) -> RobotRow:
    """Create robot `robot_id` with `token`, or give an existing robot the new token."""
    row = session.get(RobotRow, robot_id)
    if row is None:
        row = RobotRow(
            id=robot_id,
            name=name or robot_id,
            token_hash=sha256_hex(token),
            charger=charger,
            batteries=[],
        )
        session.add(row)
    else:
        row.token_hash = sha256_hex(token)
        row.name = name or row.name
        row.charger = charger or row.charger
    return row


def _job(row: JobRow) -> Job:
    return Job.model_validate(row)


def _log_failure(future: asyncio.Future[Any]) -> None:
    if not future.cancelled() and future.exception() is not None:
        log.error("fleet command failed", exc_info=future.exception())
