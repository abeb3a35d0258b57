"""The fleet hub: the single owner of fleet state, and the one place its parts meet.

Every change to robots, jobs, leases, alerts and the current map runs as a command on one
asyncio task (`call` / `submit`), so robot websockets, REST handlers and the periodic tick
never race. Commands never wait: each changes the state in memory (`jobs.JobBook`,
`robots.Roster`, `leases.ElevatorLeases`, `alerts.AlertBook`), records the change in the
`store.Store` (written by its own thread in batches) and defers what others may only hear
of once it is durable — acks and assignments to robots, answers to REST calls — until the
store says so. Browsers hear of changes through the `bus.EventBus` in coalesced frames.

Robot state reports (10 Hz per robot) do not queue as commands: each connection keeps only
its newest report, and the owner applies the newest of every robot between commands.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from functools import singledispatchmethod
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from backend.db.models import MapVersionRow
from backend.fleet import milestones
from backend.fleet.alerts import AlertBook, AlertRecord, job_alert_message
from backend.fleet.bus import EventBus
from backend.fleet.dispatcher import Candidate, Dispatcher
from backend.fleet.elevator_watch import ElevatorWatch
from backend.fleet.eta import FleetEta
from backend.fleet.events import Snapshot
from backend.fleet.jobs import Conflict, JobBook, JobRecord, NotFound
from backend.fleet.leases import ElevatorLeases, Grant, LeaseScheduler, Queued
from backend.fleet.robots import CLOSE_SILENT, Connection, RobotLive, Roster
from backend.fleet.store import Store
from backend.fleet.survey import SurveyBook
from backend.schemas.admin import Alert, Elevator
from backend.schemas.job import Job, JobCreate
from backend.schemas.robot import Robot
from backend.settings import Settings
from backend.states import JobStatus, RobotStatus
from backend.webhooks.outbox import Outbox
from maps.index import BuildingIndex
from maps.model import Building
from maps.routing import NoRoute, RideLeg, Router
from robot_agent import protocol as p

__all__ = ["Conflict", "Connection", "FleetHub", "JobRejected", "NotFound", "Overloaded"]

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


class JobRejected(ValueError):
    """A job request names something that cannot be transported; `field` is at fault."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(message)
        self.field = field
        self.message = message


class MapUnchanged(Exception):
    """The building to save is the current version's: nothing saved, no version made."""

    def __init__(self, version: int) -> None:
        super().__init__(f"the map is unchanged: version {version} is current")
        self.version = version


class Overloaded(RuntimeError):
    """The hub did not take or finish a command in time (REST answers 503)."""


@dataclass
class CurrentMap:
    version: int
    building: Building
    index: BuildingIndex
    as_dict: dict[str, Any]

    router: Router | None = None  # built on first use
    rides: dict[tuple[str, str], frozenset[str]] = field(default_factory=dict)

    @classmethod
    def of(cls, version: int, building: Building) -> CurrentMap:
        return cls(version, building, BuildingIndex(building), building.model_dump(mode="json"))

    def routes(self) -> Router:
        """The backbone router of this version (3.3.2), built once."""
        if self.router is None:
            self.router = Router(self.building)
        return self.router

    def elevators_between(self, source: str, destination: str) -> frozenset[str]:
        """The cars the route from `source` to `destination` rides (none if no route)."""
        key = (source, destination)
        if key not in self.rides:
            try:
                legs = self.routes().station_route(source, destination).legs
            except NoRoute:
                legs = []
            self.rides[key] = frozenset(leg.elevator_id for leg in legs if isinstance(leg, RideLeg))
        return self.rides[key]


TOKEN_RELOAD_S = 1.0  # unknown robot tokens reload the tokens at most this often
SNAPSHOT_REUSE_S = 1.0  # a snapshot serves the subscribers connecting this long
SNAPSHOT_QUEUED = 100  # waiting jobs in a snapshot (front of the queue)
# Robots' soft state is written in this many parts per `state_flush_interval_s`: with 1,000
# robots one batch of all of them kept a job's commit (and so its dispatch) waiting for it.
FLUSH_SLICES = 10
MIN_FLUSH_SLICE_S = 0.1  # shorter intervals (tests) are not sliced further
Command = tuple[Callable[..., Any], tuple[Any, ...], asyncio.Future[Any] | None]
_APPLY_STATES: Command = (lambda: None, (), None)


class FleetHub:
    """Owns the fleet's state; its parts are `jobs`, `robots`, `leases` and `alerts`."""

    def __init__(
        self,
        settings: Settings,
        sessions: sessionmaker[Session],
        bus: EventBus,
        dispatcher: Dispatcher,
        scheduler: LeaseScheduler,
    ) -> None:
        self.settings = settings
        self.sessions = sessions
        self.bus = bus
        self.dispatcher = dispatcher
        # The writer is a process of its own: it never waits for the request pool or the GIL.
        self.store = Store(settings.database_url, settings.sqlite_synchronous)
        self.jobs = JobBook(self.store, dispatcher.job_order)
        self.robots = Roster(self.store)
        self.alerts = AlertBook(self.store)
        self.leases = ElevatorLeases(self.store, scheduler, settings.lease_timeout_s)
        self.survey = SurveyBook()  # offsets robots read between landmarks (issue 21)
        self.outbox = Outbox(self.store, settings.webhook_retry_window_s)  # webhooks
        self.eta = FleetEta(settings)  # estimated pick-up and delivery times (issue 20)
        self.map: CurrentMap | None = None
        self._inbox: asyncio.Queue[Command] = asyncio.Queue(settings.hub_inbox_size)
        self._states: dict[str, Connection] = {}  # robots with a report not applied yet
        self._seq = itertools.count(int(time.time() * 1000))  # increasing across restarts
        self._tasks: list[asyncio.Task[None]] = []
        self._dispatch_due = False
        self._stopping = False
        self._last_dispatch = 0.0
        self._snapshot: tuple[float, int, str] | None = None  # when, position, JSON
        self._token_reload: tuple[float, asyncio.Future[None]] | None = None
        self._returning: dict[str, int] = {}  # robot -> job whose plate it was told to return
        self.jobs.on_change = self._job_changed
        self.jobs.on_step = self.outbox.job_step
        self.alerts.on_raised = self._alert_raised
        self.robots.on_change = self._robot_changed
        self.alerts.on_change = self._alert_changed
        self.leases.on_change = self._elevator_changed

    # ------------------------------------------------------------ owner task

    async def start(self) -> None:
        """Load the fleet from the database and start the owner task, store and bus."""
        await asyncio.to_thread(self._load)
        await self.store.start()
        self.bus.start()
        self._tasks = [
            asyncio.create_task(self._run(), name="fleet-hub"),
            asyncio.create_task(self._tick_loop(), name="fleet-tick"),
            asyncio.create_task(ElevatorWatch(self).run(), name="elevator-watch"),
            asyncio.create_task(self._flush_loop(), name="fleet-flush"),
        ]
        await self.call(self.dispatch)

    async def stop(self) -> None:
        self._stopping = True  # robots leave because the server does: no alerts
        for conn in list(self.robots.connections.values()):
            conn.close()
        with contextlib.suppress(Overloaded):
            await self.call(self._flush_robots)
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await task
        self._tasks = []
        await self.store.stop()

    async def call(self, fn: Callable[..., Any], *args: Any) -> Any:
        """Run `fn(*args)` on the owner task and return its result (or raise its error).

        A command that returns a future (it changed hard state) is answered when the future
        resolves, i.e. once the change is durable; the owner does not wait for it.
        """
        future: asyncio.Future[Any] = asyncio.get_running_loop().create_future()
        timeout = self.settings.hub_call_timeout_s
        try:
            async with asyncio.timeout(timeout):
                await self._inbox.put((fn, args, future))
                result = await future
                if isinstance(result, asyncio.Future):
                    result = await result
        except TimeoutError:
            raise Overloaded(f"the fleet hub did not answer within {timeout:g} s") from None
        return result

    async def submit(self, fn: Callable[..., Any], *args: Any) -> None:
        """Queue `fn(*args)` on the owner task; waits only while the inbox is full."""
        await self._inbox.put((fn, args, None))

    def state_report(self, conn: Connection, state: p.State) -> None:
        """Keep `state` as the robot's newest report; the owner applies it soon."""
        conn.latest_state = state
        conn.states_received += 1
        if not self._states:
            with contextlib.suppress(asyncio.QueueFull):
                self._inbox.put_nowait(_APPLY_STATES)
        self._states[conn.robot_id] = conn

    async def _run(self) -> None:
        while True:
            fn, args, future = await self._inbox.get()
            # A command's changes, and the dispatch pass it causes, are committed together
            # (a job event and its webhook outbox rows are durable at once) and go to the
            # writer before the robots' states and the ETAs are looked at: what the
            # command's caller waits for is not held back by them.
            with self.store.atomic():
                self._run_command(fn, args, future)
                self._dispatch_if_due()
            if self._states:
                with self.store.atomic():
                    self._apply_states()
                    self._dispatch_if_due()
            if self.eta.due(time.monotonic(), len(self.jobs.open)):
                with self.store.atomic():
                    self._refresh_etas()

    def _dispatch_if_due(self) -> None:
        # Many commands in a row share one dispatch pass, but none waits long for it.
        if self._dispatch_due and (
            self._inbox.empty() or time.monotonic() - self._last_dispatch > 0.005
        ):
            self.dispatch()

    @staticmethod
    def _run_command(
        fn: Callable[..., Any], args: tuple[Any, ...], future: asyncio.Future[Any] | None
    ) -> None:
        try:
            result = fn(*args)
        except Exception as exc:
            if future is None:
                log.exception("fleet command %s failed", getattr(fn, "__name__", fn))
            elif not future.done():
                future.set_exception(exc)
        else:
            if future is not None and not future.done():
                future.set_result(result)

    async def _tick_loop(self) -> None:
        while True:
            await asyncio.sleep(min(self.settings.state_flush_interval_s, 1.0))
            with contextlib.suppress(asyncio.QueueFull):
                self._inbox.put_nowait((self.tick, (), None))

    async def _flush_loop(self) -> None:
        interval = self.settings.state_flush_interval_s
        parts = max(1, min(FLUSH_SLICES, int(interval / MIN_FLUSH_SLICE_S)))
        part = 0
        while True:
            await asyncio.sleep(interval / parts)
            with contextlib.suppress(asyncio.QueueFull):
                self._inbox.put_nowait(
                    (self.robots.flush, (self._current_job_id, part, parts), None)
                )
            part = (part + 1) % parts

    def tick(self) -> None:
        """Periodic work: time out disconnects, overdue leases, dispatch."""
        now = time.monotonic()
        self._drop_silent(now)
        self._fail_disconnected(now)
        for lease in self.leases.overdue(now):
            self.alerts.raise_(
                "lease_overdue",
                f"robot {lease.robot_id} has held elevator {lease.elevator_id} for more than "
                f"{self.settings.lease_timeout_s:g} s; if the car is empty, release it",
                lease.robot_id,
                lease.job_id,
            )
        if now - self._last_dispatch >= self.settings.dispatch_interval_s:
            self.dispatch()

    def _flush_robots(self) -> None:
        self.robots.flush(self._current_job_id, 0, 1)

    def _send_durable(self, robot_id: str, message: p.Message) -> None:
        """Send `message` once the state it reports is written."""
        self.store.then(lambda: self.robots.send(robot_id, message))

    def _next_seq(self) -> int:
        return next(self._seq)

    # ------------------------------------------------------------ loading and views

    def _load(self) -> None:
        with self.sessions() as session:
            self.robots.load(session)
            self.jobs.load(session)
            self.alerts.load(session)
            self.leases.load(session, time.monotonic())
            self.outbox.load(session)
            for robot in self.robots.live.values():
                if robot.payload is not None and robot.payload.job_id is not None:
                    self.jobs.load_one(session, robot.payload.job_id)
            latest = session.scalar(select(MapVersionRow).order_by(MapVersionRow.version.desc()))
            if latest is not None:
                self.map = CurrentMap.of(latest.version, Building.model_validate(latest.building))
        now = time.monotonic()
        for job in self.jobs:
            robot = self.robots.live.get(job.robot_id or "")
            if robot is not None and job.status != JobStatus.queued:
                robot.disconnected_since = now  # its agent must reconnect in time
        for robot in self.robots.live.values():
            robot.connected = False

    def _current_job_id(self, robot_id: str) -> int | None:
        job = self.jobs.active_of(robot_id)
        return job.id if job else None

    def robot_view(self, robot_id: str) -> Robot:
        robot = self.robots.live.get(robot_id)
        if robot is None:
            raise NotFound(robot_id)
        return robot.view(self._current_job_id(robot_id), self.leases.holder_of(robot_id))

    def robot_views(self) -> list[Robot]:
        return [self.robot_view(robot_id) for robot_id in sorted(self.robots.live)]

    def elevator_views(self) -> list[Elevator]:
        ids = [e.id for e in self.map.building.elevators] if self.map else []
        return self.leases.views(ids)

    def job_view(self, job_id: int) -> Job | None:
        """The job as the hub holds it (open or recently ended), else None."""
        job = self.jobs.get(job_id)
        return job.view() if job else None

    def snapshot_text(self) -> tuple[str, int]:
        """A snapshot as JSON and the bus position it is current for.

        A subscriber sends it, then every frame from that position on, so a snapshot up to
        `SNAPSHOT_REUSE_S` old serves every subscriber that connects meanwhile: hundreds
        connecting at once cost one rendering. It holds the jobs on robots, the first
        `SNAPSHOT_QUEUED` waiting ones and the last 50 that ended (the rest: GET /jobs).
        """
        now = time.monotonic()
        if (
            self._snapshot is not None
            and now - self._snapshot[0] < SNAPSHOT_REUSE_S
            and self.bus.retains(self._snapshot[1])
        ):
            return self._snapshot[2], self._snapshot[1]
        self.bus.flush()  # changes recorded so far belong to the snapshot
        jobs = sorted(
            [*self.jobs.on_robots(), *self.jobs.queued(SNAPSHOT_QUEUED)], key=lambda j: j.id
        )
        snapshot = Snapshot(
            robots=self.robot_views(),
            jobs=[j.summary() for j in [*jobs, *self.jobs.recent_ended(50)]],
            queued_total=self.jobs.queued_count(),
            alerts=[a.view() for a in sorted(self.alerts.active.values(), key=lambda a: a.id)],
            elevators=self.elevator_views(),
            map_version=self.map.version if self.map else None,
        )
        self._snapshot = (now, self.bus.position, snapshot.model_dump_json())
        return self._snapshot[2], self._snapshot[1]

    # ------------------------------------------------------------ publishing

    def _robot_changed(self, robot: RobotLive) -> None:
        self.bus.changed(("robot", robot.id), lambda: self._robot_event(robot.id))

    def _robot_event(self, robot_id: str) -> str:
        robot = self.robots.live[robot_id]
        view = robot.view_json(self._current_job_id(robot_id), self.leases.holder_of(robot_id))
        return '{"type":"robot","robot":' + view + "}"

    def _job_changed(self, job: JobRecord) -> None:
        self.eta.dirty = True
        self.bus.changed(
            ("job", job.id), lambda: '{"type":"job","job":' + job.summary().model_dump_json() + "}"
        )
        if job.robot_id:
            robot = self.robots.live.get(job.robot_id)
            if robot is not None:
                self._robot_changed(robot)

    def _alert_changed(self, alert: AlertRecord) -> None:
        self.bus.changed(
            ("alert", alert.id),
            lambda: '{"type":"alert","alert":' + alert.view().model_dump_json() + "}",
        )

    def _alert_raised(self, alert: AlertRecord) -> None:
        job = self.jobs.get(alert.job_id) if alert.job_id is not None else None
        self.outbox.alert_raised(alert.view(), job.external_ref if job else None)

    def _elevator_changed(self, elevator_id: str) -> None:
        self.bus.changed(
            ("elevator", elevator_id),
            lambda: (
                '{"type":"elevator","elevator":'
                + self.leases.view(elevator_id).model_dump_json()
                + "}"
            ),
        )
        car = self.leases.scheduler.cars().get(elevator_id)
        if car is not None:
            for robot_id in [car.lease.holder] if car.lease else []:
                if robot_id in self.robots.live:
                    self._robot_changed(self.robots.live[robot_id])

    # ------------------------------------------------------------ robots

    def create_robot(
        self,
        robot_id: str,
        name: str,
        charger: str | None,
        vda5050: dict[str, Any] | None = None,
    ) -> asyncio.Future[tuple[Robot, str]]:
        """Create robot `robot_id`, or rotate its token; (robot, new token) once durable.
        With `vda5050` (manufacturer, serial number, interface) it is a VDA 5050 vehicle."""
        token = self.robots.register(robot_id, name, charger, vda5050)
        return self.store.durable((self.robot_view(robot_id), token))

    async def authenticate_robot(self, token: str | None) -> str | None:
        """The robot a token belongs to, from memory; an unknown token makes the hub reload
        the tokens from the database once (set by `labfleet robot token` meanwhile), shared
        by all connections asking within a second, so bad tokens cannot load the database."""
        robot_id = self.robots.robot_for_token(token)
        if robot_id is not None or not token:
            return robot_id
        now = time.monotonic()
        if self._token_reload is None or now - self._token_reload[0] > TOKEN_RELOAD_S:
            self._token_reload = (now, asyncio.ensure_future(self._reload_tokens()))
        with contextlib.suppress(Exception):
            await asyncio.shield(self._token_reload[1])
        return self.robots.robot_for_token(token)

    async def _reload_tokens(self) -> None:
        def read() -> list[tuple[str, str, str]]:
            with self.sessions() as session:
                return self.robots.read_tokens(session)

        rows = await asyncio.to_thread(read)
        await self.call(self.robots.take_tokens, rows)

    def robot_connected(self, conn: Connection, hello: p.Hello) -> None:
        """A robot said hello: welcome it, send the map, and settle what it missed."""
        robot = self.robots.attach(conn)
        conn.hello = hello
        offline = self._offline_alert(robot.id)
        if offline is not None:
            self.alerts.acknowledge(offline.id, "system (the robot reconnected)")
        if hello.map_version is not None:
            robot.map_version = hello.map_version
        self._take_payload(robot, hello.payload)
        robot.elevator = hello.elevator
        self._send_grants(self.leases.set_inside(robot.id, hello.elevator, time.monotonic()))
        self.robots.send(robot.id, p.Welcome(seq=self._next_seq(), robot_id=robot.id))
        if self.map is not None:
            self.robots.send(robot.id, self._map_message())
        if robot.paused:  # the agent may have restarted: it holds the robot again
            self._send_durable(robot.id, p.RobotCommand(seq=self._next_seq(), command="pause"))
        self._reconcile_job(robot, hello)
        self._reconcile_leases(robot, hello)
        self._return_payload(robot)
        self._dispatch_due = True

    def _take_payload(self, robot: RobotLive, reported: p.Payload | None) -> None:
        """The robot says what it carries; keep the job and station the fleet knows."""
        if reported is None:
            robot.payload = None
        elif reported.job_id is not None or robot.payload is None:
            robot.payload = reported
        self.robots.touch(robot)

    def _reconcile_job(self, robot: RobotLive, hello: p.Hello) -> None:
        """Match the robot's `active_jobs` with the job the fleet thinks it has."""
        listed = set(hello.active_jobs)
        job = self.jobs.active_of(robot.id)
        if job is not None:
            if job.id in listed:
                job.assign_acked = True
                self.jobs.add_event(job, "reconnected", detail="robot reconnected")
                if job.cancel_requested:
                    self._send_durable(
                        robot.id,
                        p.CancelJob(seq=self._next_seq(), job_id=job.id, reason="cancelled"),
                    )
            elif job.status == JobStatus.assigned and not job.assign_acked:
                self._send_durable(robot.id, self._assign_message(job))  # never reached it
            else:
                self._lose(job, robot)
        known = {job.id} if job is not None else set()
        for job_id in sorted(listed - known):
            stray = self.jobs.get(job_id)
            if stray is not None and stray.ended:
                continue  # its last events are on their way
            self.robots.send(
                robot.id,
                p.CancelJob(
                    seq=self._next_seq(), job_id=job_id, reason="job is not active on the server"
                ),
            )

    def _lose(self, job: JobRecord, robot: RobotLive) -> None:
        """The robot no longer has the job (its agent restarted): the job fails as lost."""
        if robot.payload is not None and robot.payload.job_id is None:
            robot.payload = p.Payload(job_id=job.id, station=job.source)
        detail = f"robot {robot.id} no longer has the job"
        if robot.payload is not None and robot.payload.job_id == job.id:
            detail += f"; its plate is on {robot.id}"
        self.jobs.transition(job, JobStatus.failed, reason="lost")
        self.jobs.add_event(job, "failed", reason="lost", detail=detail)
        self.alerts.job_failed(
            job.id, "job_failed", job_alert_message(job.id, "failed", "lost", detail), robot.id
        )
        self._job_ended(job)

    def _reconcile_leases(self, robot: RobotLive, hello: p.Hello) -> None:
        """Keep the leases of a robot that holds or stands in the car; end the others."""
        now = time.monotonic()
        for elevator_id in self.leases.held_by(robot.id):
            if elevator_id in hello.leases or elevator_id == hello.elevator:
                self._send_durable(robot.id, self._grant_message(elevator_id, robot.id))
            else:  # a fresh agent, not inside: the robot is out of the car
                self._send_grants(self.leases.release(elevator_id, robot.id, now))
        for elevator_id in hello.leases:
            if self.leases.holder_of(robot.id) != elevator_id and self._is_elevator(elevator_id):
                result = self.leases.claim(elevator_id, robot.id, None, now)
                self._answer_claim(robot.id, result)

    def robot_disconnected(self, conn: Connection, why: str = "connection closed") -> None:
        """The websocket closed (or went silent): its queue places end, its leases stay,
        the clock starts, and an alert says so whether or not the robot had a job."""
        self._states.pop(conn.robot_id, None)
        robot = self.robots.detach(conn)
        if robot is None:
            return  # replaced by a newer connection
        self.leases.scheduler.leave_queues(robot.id)
        self._elevator_views_changed()
        self.outbox.robot_disconnected(self.robot_view(robot.id))
        job = self.jobs.active_of(robot.id)
        if job is not None:
            wait = self.settings.robot_disconnect_timeout_s
            self.jobs.add_event(
                job, "disconnected", detail=f"{why}; waiting {wait:g} s for the robot"
            )
        if not self._stopping and not self._offline_alert(robot.id):
            doing = f" during job {job.id}" if job is not None else " while idle"
            self.alerts.raise_(
                "robot_offline", f"robot {robot.id} disconnected{doing}: {why}", robot.id
            )

    def _offline_alert(self, robot_id: str) -> AlertRecord | None:
        return next(
            (
                a
                for a in self.alerts.active.values()
                if a.kind == "robot_offline" and a.robot_id == robot_id
            ),
            None,
        )

    def _drop_silent(self, now: float) -> None:
        """Robots that sent nothing for the heartbeat timeout are disconnected now (their
        sockets are closed with CLOSE_SILENT); the state reports every 0.5 s are the beat."""
        timeout = self.settings.robot_heartbeat_timeout_s
        for conn in list(self.robots.connections.values()):
            if now - conn.last_heard > timeout:
                why = f"no message for {timeout:g} s"
                conn.close(CLOSE_SILENT, why)
                self.robot_disconnected(conn, why)

    def _fail_disconnected(self, now: float) -> None:
        timeout = self.settings.robot_disconnect_timeout_s
        for robot in self.robots.live.values():
            if robot.connected or robot.disconnected_since is None:
                continue
            if now - robot.disconnected_since < timeout:
                continue
            job = self.jobs.active_of(robot.id)
            if job is None:
                continue
            self.jobs.transition(job, JobStatus.failed, reason="robot_disconnected")
            detail = f"robot {robot.id} did not reconnect within {timeout:g} s"
            if robot.payload is not None:
                detail += "; its plate is still on the robot"
            self.jobs.add_event(job, "failed", reason="robot_disconnected", detail=detail)
            self.alerts.job_failed(
                job.id,
                "robot_disconnected",
                f"robot {robot.id} disconnected; job {job.id} failed",
                robot.id,
            )
            self._job_ended(job)

    def _apply_states(self) -> None:
        """Apply the newest state report of every robot that sent one."""
        states, self._states = self._states, {}
        now = time.monotonic()
        for robot_id, conn in states.items():
            state, conn.latest_state = conn.latest_state, None
            robot = self.robots.live.get(robot_id)
            if state is None or robot is None or self.robots.connections.get(robot_id) is not conn:
                continue
            could_work = robot.takes_work
            was_inside = robot.elevator
            self.robots.apply_state(robot, state)
            self._check_battery(robot)
            if robot.elevator != was_inside:
                self._send_grants(self.leases.set_inside(robot.id, robot.elevator, now))
            if robot.payload is not None and state.job_id is None:
                self._return_payload(robot)
            if robot.takes_work and not could_work:
                self._dispatch_due = True

    def _check_battery(self, robot: RobotLive) -> None:
        percent = robot.battery_percent
        if percent is None:
            return
        low = percent < self.settings.min_battery_percent
        if low and not robot.battery_alerted:
            robot.battery_alerted = True
            self.alerts.raise_(
                "battery_low", f"robot {robot.id} battery at {percent:.0f} %", robot.id
            )
        elif not low and percent >= self.settings.min_battery_percent + 5:
            robot.battery_alerted = False

    # ------------------------------------------------------------ cargo

    def _return_payload(self, robot: RobotLive) -> None:
        """A robot with a plate and no job puts the plate back before it takes new work."""
        payload = robot.payload
        if (
            payload is None
            or payload.job_id is None
            or not robot.connected
            or robot.elevator is not None
            or self.jobs.active_of(robot.id) is not None
            or self._returning.get(robot.id) == payload.job_id
        ):
            return
        job = self.jobs.get(payload.job_id)
        station = self.settings.drop_station or payload.station or (job.source if job else None)
        self._returning[robot.id] = payload.job_id
        if job is None or station is None:
            self.alerts.raise_(
                "payload_unknown",
                f"robot {robot.id} carries a plate of job {payload.job_id} that the fleet "
                "cannot place; take it off the robot",
                robot.id,
                payload.job_id,
            )
            return
        self.jobs.add_event(
            job,
            "payload_return",
            detail=f"the plate is on {robot.id}; it takes it back to {station}",
            robot_id=robot.id,
        )
        message = p.ReturnPayload(
            seq=self._next_seq(),
            job_id=job.id,
            station=station,
            event_seq_from=self.jobs.next_robot_event_seq(job),
            reason=job.reason or "",
        )
        self._send_durable(robot.id, message)

    # ------------------------------------------------------------ messages from robots

    @singledispatchmethod
    def on_message(self, message: p.Message, conn: Connection) -> None:
        """Handle one parsed message of a connected robot (dispatch by class)."""
        self._refuse(conn, message, "unexpected", f"unexpected {type(message).__name__}")

    def _refuse(self, conn: Connection, message: p.Message, code: str, text: str) -> None:
        self.robots.send(
            conn.robot_id,
            p.ErrorReply(seq=self._next_seq(), code=code, message=text, ref_seq=message.seq),
        )

    @on_message.register
    def _on_job_event(self, message: p.JobEvent, conn: Connection) -> None:
        job = self.jobs.get(message.job_id)
        if job is None or job.robot_id != conn.robot_id:
            self._refuse(
                conn,
                message,
                "unknown_job",
                f"job {message.job_id} is not assigned to {conn.robot_id}",
            )
            return
        ack = p.Ack(seq=self._next_seq(), ack_seq=message.seq)
        if message.event_seq in job.robot_seqs:
            self._send_durable(conn.robot_id, ack)  # a retransmission
            return
        was_ended = job.ended
        for milestone in milestones.reached(job, message.kind, message.phase, message.reason):
            self.jobs.reach(job, milestone)
        self.jobs.add_event(
            job,
            message.kind,
            phase=message.phase,
            reason=message.reason,
            detail=message.detail,
            robot_event_seq=message.event_seq,
            robot_id=conn.robot_id,
        )
        self._apply_event(job, message, conn.robot_id)
        robot, router = self.robots.live.get(conn.robot_id), self.map.routes() if self.map else None
        cars = self.leases.scheduler.cars()
        self.eta.observe_event(job, message.kind, robot, router, cars, time.monotonic())
        self._send_durable(conn.robot_id, ack)
        if job.ended and not was_ended:
            self._job_ended(job)

    def _apply_event(self, job: JobRecord, message: p.JobEvent, robot_id: str) -> None:
        """Update the job's status and phase from one robot event; raise an alert if due."""
        if message.kind in {"accepted", "started", "phase"} and not job.ended:
            job.assign_acked = True
        if message.phase is not None and not job.ended:
            job.phase = message.phase
        if message.kind == "landmark_unknown":  # issue 21: for the map editors, once
            self.alerts.raise_once("landmark_unknown", message.detail, robot_id, job.id)
            self.jobs.changed(job)
            return
        if message.kind == "problem":
            job.reason = message.reason or job.reason
            if message.reason == "elevator_failure":
                self._elevator_failed(job, robot_id, message.detail)
            self.jobs.changed(job)
            # Raised at once; if the job then fails, `AlertBook.job_failed` turns it into
            # the one failure alert, so it stays a problem alert only when the job goes on.
            self.alerts.raise_(
                "job_problem",
                job_alert_message(job.id, "problem", message.reason, message.detail),
                robot_id,
                job.id,
            )
            return
        target = EVENT_STATUS.get(message.kind)
        if target is None or job.status == target:
            self.jobs.changed(job)
            return
        if not job.status.can_become(target):
            log.info("job %s: ignoring %s in status %s", job.id, message.kind, job.status)
            return
        reason = message.reason or ("cancelled" if target == JobStatus.cancelled else None)
        if target == JobStatus.failed:
            reason = reason or "failed"
        self.jobs.transition(job, target, reason=reason)
        if target == JobStatus.failed:
            detail = message.detail or next(
                (
                    e.detail
                    for e in reversed(job.events)
                    if e.kind == "problem" and e.reason == reason
                ),
                "",
            )
            self.alerts.job_failed(
                job.id, "job_failed", job_alert_message(job.id, "failed", reason, detail), robot_id
            )

    def _refresh_etas(self) -> None:
        """Re-estimate every open job's ETAs; a move of more than `eta_min_change_s` is
        published and sent as `job.eta_changed`."""
        self.eta.refresh(
            time.monotonic(),
            list(self.jobs),
            self.jobs.queued(self.settings.eta_max_queued),
            self.robots.live,
            self.leases.scheduler.cars(),
            self.map.routes() if self.map else None,
            publish=self._job_changed,
            notify=lambda job: self.outbox.job_step(job, "eta_changed"),
        )

    def _job_ended(self, job: JobRecord) -> None:
        """Free what a finished, failed or cancelled job held (its places in car queues)."""
        self.leases.scheduler.drop_job(job.id)
        self._elevator_views_changed()
        self._dispatch_due = True

    @on_message.register
    def _on_ack(self, message: p.Ack, conn: Connection) -> None:
        acked = conn.pending.pop(message.ack_seq, None)
        if isinstance(acked, p.AssignJob):
            job = self.jobs.get(acked.job_id)
            if job is not None and job.robot_id == conn.robot_id and not job.assign_acked:
                job.assign_acked = True
                self.jobs.changed(job)

    @on_message.register
    def _on_map_ack(self, message: p.MapAck, conn: Connection) -> None:
        robot = self.robots.live[conn.robot_id]
        robot.map_version = message.map_version
        self.robots.touch(robot)

    @on_message.register
    def _on_lease_request(self, message: p.LeaseRequest, conn: Connection) -> None:
        if not self._is_elevator(message.elevator_id):
            self._refuse(
                conn,
                message,
                "unknown_elevator",
                f"elevator {message.elevator_id!r} is not in map version "
                f"{self.map.version if self.map else '-'}",
            )
            return
        result = self.leases.claim(
            message.elevator_id, conn.robot_id, message.job_id, time.monotonic()
        )
        self._answer_claim(conn.robot_id, result)

    def _answer_claim(self, robot_id: str, result: Grant | Queued) -> None:
        if isinstance(result, Queued):
            self.robots.send(
                robot_id,
                p.LeaseQueued(
                    seq=self._next_seq(), elevator_id=result.elevator_id, position=result.position
                ),
            )
        else:
            self._send_durable(robot_id, self._grant_message(result.elevator_id, robot_id))

    @on_message.register
    def _on_lease_release(self, message: p.LeaseRelease, conn: Connection) -> None:
        grants = self.leases.release(message.elevator_id, conn.robot_id, time.monotonic())
        self._send_grants(grants)

    @on_message.register
    def _on_survey_readings(self, message: p.SurveyReadings, conn: Connection) -> None:
        self.survey.add(conn.robot_id, message)

    def survey_rows(self, version: int | None) -> tuple[int | None, list[dict[str, Any]]]:
        """(map version, its pair statistics); the current version when None."""
        if version is None:
            version = self.map.version if self.map is not None else None
        return version, self.survey.rows(version) if version is not None else []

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

    @on_message.register
    def _on_hello(self, message: p.Hello, conn: Connection) -> None:
        self._refuse(conn, message, "unexpected", "hello was already received")

    def _withdraw(self, job_id: int, robot_id: str, why: str) -> None:
        """The robot refused an assignment: the job goes back to the queue, not lost."""
        job = self.jobs.get(job_id)
        if job is None or job.robot_id != robot_id or job.status != JobStatus.assigned:
            return
        self.jobs.add_event(job, "withdrawn", detail=f"{robot_id} refused it ({why})")
        self.jobs.transition(job, JobStatus.queued)
        robot = self.robots.live.get(robot_id)
        if robot is not None:
            # Not available again until its next state report says so.
            robot.status = RobotStatus.unknown
            self.robots.touch(robot)
        self._dispatch_due = True

    # ------------------------------------------------------------ leases

    def _is_elevator(self, elevator_id: str) -> bool:
        return self.map is not None and elevator_id in self.map.index.elevators

    def _grant_message(self, elevator_id: str, robot_id: str) -> p.LeaseGranted:
        car = self.leases.scheduler.cars().get(elevator_id)
        job_id = car.lease.job_id if car and car.lease and car.lease.holder == robot_id else None
        return p.LeaseGranted(seq=self._next_seq(), elevator_id=elevator_id, job_id=job_id)

    def _send_grants(self, grants: list[Grant]) -> None:
        for grant in grants:
            self._send_durable(
                grant.robot_id, self._grant_message(grant.elevator_id, grant.robot_id)
            )

    def release_lease(self, elevator_id: str, by: str) -> asyncio.Future[Elevator]:
        """An operator says the car is empty: end its lease (and pass it on) once durable."""
        car = self.leases.scheduler.cars().get(elevator_id)
        if car is None or car.lease is None:
            if not self._is_elevator(elevator_id):
                raise NotFound(elevator_id)
            raise Conflict(f"nobody holds elevator {elevator_id}")
        holder = car.lease.holder
        self.leases.occupants.get(elevator_id, set()).discard(holder)
        self._send_grants(self.leases.release(elevator_id, holder, time.monotonic()))
        self.alerts.raise_(
            "lease_released",
            f"{by} released elevator {elevator_id} from robot {holder}",
            holder,
            car.lease.job_id if car.lease else None,
        )
        return self.store.durable(self.leases.view(elevator_id))

    def _elevator_views_changed(self) -> None:
        for elevator_id in self.leases.scheduler.cars():
            self._elevator_changed(elevator_id)

    # ------------------------------------------------------------ jobs

    def create_job(
        self, spec: JobCreate, created_by: str, idempotency_key: str | None
    ) -> tuple[int, bool] | asyncio.Future[tuple[int, bool]]:
        """Queue a new job (or find the one made with the same key): (job id, created).

        A new job is answered once it is written.
        """
        if idempotency_key:
            existing = self.jobs.by_idempotency_key(idempotency_key)
            if existing is not None:
                return existing, False
        floors = self._check_stations(spec)
        job = self.jobs.create(
            source=spec.source,
            destination=spec.destination,
            floors=floors,
            priority=spec.priority,
            external_ref=spec.external_ref,
            note=spec.note,
            idempotency_key=idempotency_key,
            created_by=created_by,
        )
        self._hold_jobs([job])
        self._dispatch_due = True
        return self.store.durable((job.id, True))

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

    def cancel_job(self, job_id: int, by: str) -> asyncio.Future[Job]:
        """Cancel a queued job at once; ask the robot to stop an assigned or running one."""
        job = self.jobs.require(job_id)
        if job.ended:
            raise Conflict(f"job {job_id} already {job.status}")
        robot_has_it = job.robot_id in self.robots.connections or job.assign_acked
        if job.status == JobStatus.queued or (
            job.status == JobStatus.assigned and not robot_has_it
        ):
            self.jobs.transition(job, JobStatus.cancelled, reason="cancelled")
            self.jobs.add_event(job, "cancelled", reason="cancelled", detail=f"by {by}")
            self._job_ended(job)
        else:
            job.cancel_requested = True
            self.jobs.add_event(job, "cancel_requested", detail=f"by {by}")
            if job.robot_id:
                self._send_durable(
                    job.robot_id,
                    p.CancelJob(seq=self._next_seq(), job_id=job.id, reason=f"cancelled by {by}"),
                )
        return self.store.durable(job.view())

    def dispatch(self) -> None:
        """Place waiting jobs on available robots (the dispatcher decides, the hub applies)."""
        self._dispatch_due = False
        self._last_dispatch = time.monotonic()
        if self.map is None or not self.jobs.queued_count():
            return
        candidates = [
            # id, connected, status, battery_percent, busy (positional: twice as fast)
            Candidate(robot.id, robot.connected, robot.status, robot.battery_percent, False)
            for robot in self.robots.live.values()
            if robot.takes_work and self.jobs.active_of(robot.id) is None
        ]
        if not candidates:
            return
        waiting = self.jobs.waiting(len(candidates), lambda job: job.waiting_for is None)
        for assignment in self.dispatcher.dispatch(waiting, candidates):
            job = self.jobs.require(assignment.job_id)
            robot = self.robots.live[assignment.robot_id]
            self.jobs.assign(job, robot.id, self.map.version)
            self.jobs.add_event(
                job,
                "assigned",
                robot_id=robot.id,
                detail=f"to {robot.id} at {robot.battery_percent:.0f} % battery, "
                f"map v{self.map.version}",
            )
            self._send_durable(robot.id, self._assign_message(job))

    def _assign_message(self, job: JobRecord) -> p.AssignJob:
        return p.AssignJob(
            seq=self._next_seq(),
            job_id=job.id,
            order_id=f"job-{job.id}",
            source=job.source,
            destination=job.destination,
            map_version=job.map_version or 0,
            priority=job.priority,
        )

    # ------------------------------------------------------------ map

    def _map_message(self) -> p.MapUpdate:
        assert self.map is not None
        return p.MapUpdate(
            seq=self._next_seq(), map_version=self.map.version, building=self.map.as_dict
        )

    def save_map(
        self, building: Building, note: str, by: str, overrides: Sequence[str] = ()
    ) -> asyncio.Future[MapVersionRow]:
        """Store `building` (already validated) as the next version; robots get it once
        it is written. `overrides` are the problems `by` forced the save past (recorded
        with the version). Raises MapUnchanged when it is the current version's building."""
        if self.map is not None and building.model_dump(mode="json") == self.map.as_dict:
            raise MapUnchanged(self.map.version)
        forced = list(overrides)
        row = MapVersionRow(
            version=(self.map.version if self.map else 0) + 1,
            building=building.model_dump(mode="json"),
            created_by=by,
            note=note,
            created_at=datetime.now(UTC),
            forced_by=by if forced else None,
            overrides=forced or None,
        )
        self.store.insert(
            MapVersionRow.__table__,  # type: ignore[arg-type]
            {
                "version": row.version,
                "building": row.building,
                "created_by": by,
                "note": note,
                "created_at": row.created_at,
                "forced_by": row.forced_by,
                "overrides": row.overrides,
            },
        )
        self.map = CurrentMap.of(row.version, building)
        self.store.then(lambda: self.robots.send_all(self._map_message()))
        self.bus.changed(("map", None), lambda: f'{{"type":"map","version":{row.version}}}')
        for elevator in building.elevators:
            self._elevator_changed(elevator.id)
        self._hold_jobs(self.jobs.queued(self.jobs.queued_count()))  # routes may differ
        return self.store.durable(row)

    # ------------------------------------------------------------ alerts

    def acknowledge_alert(self, alert_id: int, by: str) -> asyncio.Future[Alert]:
        alert = self.alerts.acknowledge(alert_id, by)
        if alert is None:
            raise NotFound(alert_id)
        return self.store.durable(alert.view())

    # ------------------------------------------------------------ operators' commands

    def command_robot(
        self, robot_id: str, command: str, reason: str, by: str
    ) -> asyncio.Future[Robot]:
        """Pause, resume or send a robot to its charger (`RobotCommand`); the answer once
        the pause is written. A pause holds whatever drives the robot, job or not."""
        robot = self.robots.live.get(robot_id)
        if robot is None:
            raise NotFound(robot_id)
        job = self.jobs.active_of(robot_id)
        if command == "go_charge":
            if job is not None:
                raise Conflict(f"robot {robot_id} is on job {job.id}; cancel the job instead")
            if not robot.connected:
                raise Conflict(f"robot {robot_id} is not connected")
            if robot.paused:
                raise Conflict(f"robot {robot_id} is paused; resume it first")
        else:
            self.robots.set_paused(robot, command == "pause")
            self._dispatch_due = True
            if job is not None:
                words = "paused" if robot.paused else "resumed"
                self.jobs.add_event(job, words, detail=f"{words} by {by}" + _why(reason))
        message = p.RobotCommand(seq=self._next_seq(), command=command, reason=reason)
        self._send_durable(robot_id, message)  # type: ignore[arg-type]
        return self.store.durable(self.robot_view(robot_id))

    def set_robot_service(
        self, robot_id: str, reason: str | None, by: str
    ) -> asyncio.Future[Robot]:
        """Take a robot out of service (dispatch skips it; a job it has runs to its end), or
        back in (`reason` None)."""
        robot = self.robots.live.get(robot_id)
        if robot is None:
            raise NotFound(robot_id)
        self.robots.set_service(robot, reason, by)
        self._dispatch_due = True
        return self.store.durable(self.robot_view(robot_id))

    def set_elevator_service(
        self, elevator_id: str, reason: str | None, by: str
    ) -> asyncio.Future[Elevator]:
        """Take a car out of service (jobs whose route rides it wait in the queue, saying
        why; no lease is granted for it), or back in (`reason` None: they go on)."""
        if not self._is_elevator(elevator_id):
            raise NotFound(elevator_id)
        self.leases.set_service(elevator_id, reason, by)
        if reason is None:
            self._send_grants(self.leases.grant_waiting(elevator_id, time.monotonic()))
        self._hold_jobs(self.jobs.queued(self.jobs.queued_count()))
        self._dispatch_due = True
        return self.store.durable(self.leases.view(elevator_id))

    def _elevator_failed(self, job: JobRecord, robot_id: str, detail: str) -> None:
        """A robot's ride failed: the panel lists it under the car it held or was to ride."""
        car = self.leases.holder_of(robot_id)
        if car is None and self.map is not None:
            car = next(iter(sorted(self.map.elevators_between(job.source, job.destination))), None)
        if car is not None:
            self.leases.failed(car, f"robot {robot_id}: {detail}", job.id)

    def _hold_jobs(self, jobs: list[JobRecord]) -> None:
        """Mark the queued jobs whose route rides a car out of service as waiting for it
        (dispatch passes them over), and free the others."""
        out = self.leases.out_of_service
        for job in jobs:
            why = None
            if out and self.map is not None:
                rides = self.map.elevators_between(job.source, job.destination)
                needed = sorted(rides & out.keys())
                if needed:
                    note = out[needed[0]]
                    why = f"elevator {needed[0]} is out of service: {note.reason}"
            if why == job.waiting_for:
                continue
            job.waiting_for = why
            if why is not None:
                self.jobs.add_event(job, "held", detail=f"waiting: {why}")
            else:
                self.jobs.add_event(job, "released", detail="the elevator is back in service")

    # ------------------------------------------------------------ health

    def health(self) -> dict[str, Any]:
        """Figures for /health: how busy the owner and the store are."""
        return {
            "inbox": self._inbox.qsize(),
            "store_pending": self.store.pending(),
            "store_error": self.store.last_error,
            "robots_connected": len(self.robots.connections),
            "jobs_queued": self.jobs.queued_count(),
            "eta": self.eta.figures(),
        }


def _why(reason: str) -> str:
    return f": {reason}" if reason else ""
