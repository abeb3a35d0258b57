"""ITMS: one transport job split into sub-tasks and executed (paper 3.3.1, 3.3.2 a-f).

charger -> source station (grasp) -> destination station (place) -> charger, each leg over
the backbone (and through the elevator when the floors differ). Every phase is reported;
on a problem the remaining sub-tasks are dropped, the RRC is told why, and the robot drives
back to its charger. A plate left on the robot after its job ended is put down again by a
`PlateReturn` when the RRC sends `return_payload`.

Each task gets one `JobContext` from the agent (the job's map version, the robot's RMC and
navigator, the settings, the elevator handler, the lease port, the stop token and the event
emitter) and passes it down; nothing here reaches back into the agent.

Doors on a leg are opened before the robot reaches them (robot_agent.doors); the way home
ends with the paper's docking: approach point, rotate, reverse onto the charger with
StarGazer corrections, confirm the charging current (paper 4, Fig. 12 n-o).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from typing import Protocol

from maps.index import BuildingIndex
from maps.routing import DriveLeg, NoRoute, RideLeg, Route, Router, nearest_node
from robot_agent.doors import DoorOnRoute, DoorOpener, DoorShut, approach_point, doors_by_stretch
from robot_agent.leases import Claim
from robot_agent.navigation import NEVER_STOP, NavigationError, Navigator, Stopped, StopToken
from robot_agent.protocol import JobEventKind, Payload, Phase, ProblemReason
from robot_agent.rmc import RmcClient, RmcConnectionError, RmcError
from robot_agent.settings import AgentSettings

Point = tuple[float, float]

EmitEvent = Callable[..., Awaitable[None]]
Report = Callable[..., Awaitable[None]]  # report(phase, detail="") from inside a leg


class Problem(Exception):
    """A sub-task failed; `reason` is what the RRC is told."""

    def __init__(self, reason: ProblemReason, detail: str) -> None:
        super().__init__(detail)
        self.reason = reason
        self.detail = detail


@dataclass
class MapContext:
    """Everything derived from one map version."""

    version: int
    index: BuildingIndex
    router: Router
    doors: dict[tuple[int, frozenset[str]], DoorOnRoute] = field(default_factory=dict)

    @classmethod
    def of(cls, version: int, index: BuildingIndex) -> MapContext:
        """The context of map `version`: its index, router and door stretches."""
        return cls(version, index, Router(index.building), doors_by_stretch(index))


class LeasePort(Protocol):
    """The RRC's elevator leases as a ride sees them (robot_agent.leases.Leases)."""

    @property
    def held(self) -> str | None: ...

    async def acquire(self, claim: Claim, wait_s: float) -> None: ...

    async def release(self, elevator_id: str) -> None: ...


class ElevatorRide:
    """The elevator handler's interface as the ITMS sees it (paper 3.4)."""

    async def ride(
        self,
        leg: RideLeg,
        job: JobContext,
        report: Report,
        entry: tuple[float, float],
        cabin: tuple[float, float],
        exit_point: tuple[float, float],
    ) -> None:  # pragma: no cover - interface
        raise Problem("elevator_failure", "no elevator handler on this robot")


async def no_events(**_event: object) -> None:
    """The emitter of work that belongs to no job (leaving a car after a restart)."""


@dataclass
class JobContext:
    """What one job (or errand of the robot) runs with, handed down from the agent.

    `map` is the job's own map version for its whole run (a newer map the RRC pushes
    meanwhile is for the next job); `stop` is its cancel.
    """

    job_id: int | None
    map: MapContext
    nav: Navigator
    rmc: RmcClient
    settings: AgentSettings
    elevator: ElevatorRide
    leases: LeasePort
    charger: str | None
    emit: EmitEvent = no_events
    battery_percent: Callable[[], Awaitable[float]] | None = None
    stop: StopToken = field(default_factory=StopToken)


class Errand:
    """Work of one job on the robot: routes, elevator rides, the arm, the way home."""

    def __init__(self, job: JobContext) -> None:
        self.job = job
        self.job_id = job.job_id
        self.ctx = job.map
        self.nav = job.nav
        self.rmc = job.rmc
        self.settings = job.settings
        self.elevator = job.elevator
        self.charger = job.charger
        self.phase: Phase | None = None
        self.holding = False  # a plate is on the robot (grasped, not yet placed)

    async def _event(
        self, kind: JobEventKind, reason: ProblemReason | None = None, detail: str = ""
    ) -> None:
        await self.job.emit(kind=kind, phase=self.phase, reason=reason, detail=detail)

    async def _phase(self, phase: Phase, detail: str = "") -> None:
        self.phase = phase
        await self._event("phase", detail=detail)

    # ------------------------------------------------------------- sub-tasks

    def _route_to_station(self, station_id: str) -> Route:
        """The route from where the robot is to `station_id`; Problem(wrong_points) if none."""
        node = self.ctx.index.station_node(station_id)
        if node is None:
            raise Problem(
                "wrong_points", f"station {station_id!r} is not in map version {self.ctx.version}"
            )
        pose = self.nav.pose
        if pose is None:
            raise Problem("wrong_points", "the robot does not know where it is")
        start = nearest_node(self.ctx.index, pose.floor, pose.x, pose.y)
        try:
            return self.ctx.router.route((pose.floor, start), (node.floor, node.node.id))
        except NoRoute as exc:
            raise Problem("wrong_points", str(exc)) from None

    async def _drive_to_station(self, station_id: str, stop: StopToken) -> None:
        route = self._route_to_station(station_id)
        await self._drive(route, stop)
        found = self.ctx.index.station(station_id)
        assert found is not None
        await self.nav.turn_to(found[1].heading)

    async def _drive(self, route: Route, stop: StopToken, dock: bool = False) -> None:
        """Follow a route; around each ride the elevator handler drives entry <-> cabin.

        A leg into an elevator ends `..., entry, cabin`; the leg out of it starts
        `cabin, entry, ...` (maps.routing). The ITMS drives up to the entry point and from
        the exit point on; the handler does the rest (3.4). With `dock` the last point (the
        charger) is left to `_dock`.
        """
        legs = route.legs
        for k, leg in enumerate(legs):
            if isinstance(leg, RideLeg):
                before, after = legs[k - 1], legs[k + 1]
                assert isinstance(before, DriveLeg) and isinstance(after, DriveLeg)
                travel = self.phase
                await self.elevator.ride(
                    leg,
                    self.job,
                    self._phase,
                    entry=before.points[-2],
                    cabin=before.points[-1],
                    exit_point=after.points[1],
                )
                stop.check()  # a cancel during the ride takes effect here
                if travel is not None:
                    await self._phase(travel)
                continue
            nodes, points = leg.nodes, leg.points
            if k > 0 and isinstance(legs[k - 1], RideLeg):
                nodes, points = nodes[2:], points[2:]  # out of the cabin already
            if k + 1 < len(legs) and isinstance(legs[k + 1], RideLeg):
                nodes, points = nodes[:-2], points[:-2]  # the handler aligns at the entry
            last = k == len(legs) - 1
            if last and dock:
                nodes, points = nodes[:-1], points[:-1]
            if not points:
                continue
            tol = self.settings.station_tolerance_m if last else self.settings.waypoint_tolerance_m
            await self._drive_leg(leg.floor, nodes, points, tol, stop)

    async def _drive_leg(
        self, floor: int, nodes: list[str], points: list[Point], tol: float, stop: StopToken
    ) -> None:
        """Follow one floor's points; stop before each door on them and open it first."""
        stretch: list[Point] = []
        for k, point in enumerate(points):
            stretch.append(point)
            ahead = None
            if k + 1 < len(points):
                ahead = self.ctx.doors.get((floor, frozenset((nodes[k], nodes[k + 1]))))
            if ahead is None:
                continue
            wait_at = approach_point(point, ahead.centre, self.settings.door_lookahead_m)
            if wait_at != point:
                stretch.append(wait_at)
            await self._follow(stretch, self.settings.waypoint_tolerance_m, stop)
            await self._open_door(ahead)
            stretch = []
        if stretch:
            await self._follow(stretch, tol, stop)

    async def _follow(self, points: list[Point], tol: float, stop: StopToken) -> None:
        try:
            await self.nav.follow(points, tol, stop)
        except NavigationError as exc:
            raise Problem("wrong_points", str(exc)) from None

    async def _open_door(self, ahead: DoorOnRoute) -> None:
        try:
            await DoorOpener(self.rmc, self.nav, self.settings).open(ahead)
        except DoorShut as exc:
            raise Problem("door_failure", str(exc)) from None

    async def _go_charge(self, stop: StopToken) -> None:
        """Drive to the home charger and dock on it (charging current confirmed)."""
        if self.charger is None:
            raise Problem("wrong_points", "the robot has no home charger")
        await self._drive(self._route_to_station(self.charger), stop, dock=True)
        await self._phase("docking")
        await self._dock(self.charger)

    async def _dock(self, charger: str) -> None:
        """Paper 4 (Fig. 12 n-o): approach point, rotate, reverse onto the charger.

        The approach point lies `dock_approach_m` in front of the charger along its heading
        (the heading the robot faces when docked); the robot turns to that heading and
        reverses, correcting by StarGazer at every step, until it is within
        `dock_tolerance_m`; then waits `dock_current_wait_s` for charging current. Tried
        `dock_tries` times; Problem(docking_failure) when no current comes.
        """
        found = self.ctx.index.station(charger)
        node = self.ctx.index.station_node(charger)
        assert found is not None and node is not None
        heading = found[1].heading
        s = self.settings
        h = math.radians(heading)
        approach = (
            node.x + s.dock_approach_m * math.cos(h),
            node.y + s.dock_approach_m * math.sin(h),
        )
        for _ in range(s.dock_tries):
            try:
                await self.nav.drive_to(*approach, s.waypoint_tolerance_m / 2)
                await self.nav.turn_to(heading)
                await self.nav.reverse_to(node.x, node.y, s.dock_tolerance_m)
                await self.nav.turn_to(heading)  # in place: square on the contacts
            except NavigationError as exc:
                raise Problem("docking_failure", f"could not reach {charger}: {exc}") from None
            if await self._charging_current(s.dock_current_wait_s):
                return
        raise Problem(
            "docking_failure",
            f"no charging current on {charger} after {s.dock_tries} dockings "
            f"({s.dock_current_wait_s:.0f} s each)",
        )

    async def _charging_current(self, wait_s: float) -> bool:
        started = await self.rmc.clock()
        while True:
            with contextlib.suppress(RmcError, RmcConnectionError):
                if (await self.rmc.power()).charging:
                    return True
            if await self.rmc.clock() - started >= wait_s:
                return False
            await self.rmc.sleep(0.2)

    async def _arm(self, op: Callable[[], Awaitable[object]]) -> None:
        try:
            await op()
        except RmcError as exc:
            raise Problem("arm_failure", f"{exc.code}: {exc.message}") from None

    async def _return_home(self, after: str) -> None:
        """3.3.2 (e)-(f): back to the charger whatever happened before; never cancelled."""
        try:
            await self._phase("to_charger")
            await self._go_charge(NEVER_STOP)
        except (Problem, NavigationError) as exc:
            named = isinstance(exc, Problem) and exc.reason in ("docking_failure", "door_failure")
            reason = exc.reason if isinstance(exc, Problem) and named else "lost"
            await self._event("problem", reason=reason, detail=f"could not return home: {exc}")


class Transport(Errand):
    """Executes one transport job on one robot."""

    def __init__(self, job: JobContext, source: str, destination: str) -> None:
        super().__init__(job)
        assert job.charger is not None and job.battery_percent is not None
        self.battery_percent = job.battery_percent
        self.charger: str = job.charger
        self.source = source
        self.destination = destination
        self.ended = False  # the final event is being sent: the robot is free

    @property
    def payload(self) -> Payload | None:
        """The plate on board: grasped for this job at its source."""
        return Payload(job_id=self.job_id, station=self.source) if self.holding else None

    async def run(self) -> None:
        """Run the job to its end; never raises for job-level failures."""
        await self._event("started")
        try:
            for travel, station, op_phase, op in (
                ("to_source", self.source, "grasping", self.rmc.grasp),
                ("to_destination", self.destination, "placing", self.rmc.place),
            ):
                await self._ensure_battery(station)
                await self._phase(travel)
                await self._drive_to_station(station, self.job.stop)
                await self._phase(op_phase)
                await self._arm(op)
                self.holding = op_phase == "grasping"
        except Stopped:
            await self._return_plate("the job was cancelled")
            await self._return_home(after="cancelled")
            self.ended = True
            await self._event("cancelled", reason="cancelled", detail="cancelled by the RRC")
            return
        except Problem as problem:
            await self._event("problem", reason=problem.reason, detail=problem.detail)
            await self._return_plate(problem.detail)
            await self._return_home(after="failed")
            self.ended = True
            await self._event("failed", reason=problem.reason, detail=problem.detail)
            return
        await self._return_home(after="finished")
        self.ended = True
        await self._event("finished")

    def _battery_needed(self, station_id: str) -> tuple[float, float]:
        """(percent, metres) for the next leg to `station_id` plus the way home from there."""
        legs = [self._route_to_station(station_id)]
        if station_id == self.source:
            legs.append(self.ctx.router.station_route(self.source, self.destination))
            station_id = self.destination
        try:
            legs.append(self.ctx.router.station_route(station_id, self.charger))
        except NoRoute as exc:
            raise Problem("wrong_points", str(exc)) from None
        metres = sum(r.length_m for r in legs)
        percent = metres * self.settings.battery_per_metre + self.settings.battery_reserve_percent
        return percent, metres

    async def _ensure_battery(self, station_id: str) -> None:
        """Issue 4: start a leg only if the battery covers it and the way back to a charger.

        Otherwise report `battery_low`, drive to the charger, charge until it does, and go
        on with the same job: the job is reported, never dropped.
        """
        needed, metres = self._battery_needed(station_id)
        have = await self.battery_percent()
        if have >= needed:
            return
        await self._event(
            "problem",
            reason="battery_low",
            detail=f"battery {have:.0f}% is below the {needed:.0f}% the next leg and the way "
            f"home need ({metres:.0f} m); charging first",
        )
        travel = self.phase
        await self._phase("to_charger")
        await self._go_charge(self.job.stop)
        await self._phase("charging")
        while have < needed:
            self.job.stop.check()
            await self.rmc.sleep(self.settings.charge_check_s)
            have = await self.battery_percent()
        if travel is not None:
            self.phase = travel

    async def _return_plate(self, why: str) -> None:
        """A plate must not ride home on the robot: put it back where it was grasped."""
        if not self.holding:
            return
        self.job.stop.clear()  # a second cancel stops the way back
        try:
            await self._phase("to_source", detail=f"returning the plate to {self.source}: {why}")
            await self._drive_to_station(self.source, self.job.stop)
            await self._phase("placing", detail=f"putting the plate back at {self.source}")
            await self._arm(self.rmc.place)
            self.holding = False
        except (Problem, Stopped) as exc:
            await self._event(
                "problem", reason="arm_failure", detail=f"still holding the plate: {exc}"
            )


class PlateReturn(Errand):
    """`return_payload`: put the plate of an ended job down at `station`, then go home.

    The plate is on the robot from the start (the job that grasped it has ended); the events
    belong to that job. A failed place leaves the plate on board and reported.
    """

    def __init__(self, job: JobContext, station: str) -> None:
        super().__init__(job)
        self.station = station
        self.holding = True
        self.placed = False

    @property
    def payload(self) -> Payload | None:
        return Payload(job_id=self.job_id, station=self.station) if self.holding else None

    async def run(self) -> None:
        """Drive to the station, place, report `returned`, go home; never raises for failures."""
        try:
            await self._phase("to_source", detail=f"returning the plate to {self.station}")
            await self._drive_to_station(self.station, NEVER_STOP)  # nothing cancels this
            await self._phase("placing", detail=f"putting the plate down at {self.station}")
            await self._arm(self.rmc.place)
        except (Problem, Stopped) as exc:
            reason = exc.reason if isinstance(exc, Problem) else "arm_failure"
            with contextlib.suppress(RmcError, RmcConnectionError):
                self.holding = await self.rmc.gripper()
            where = "the plate is still on the robot" if self.holding else "the gripper is empty"
            await self._event("problem", reason=reason, detail=f"{where}: {exc}")
        else:
            self.holding = False
            self.placed = True
            await self._event("returned", detail=f"plate put down at {self.station}")
        await self._return_home(after="returned")


class ChargerRun(Errand):
    """An operator sent the idle robot home: drive to its charger and dock (3.3.2 f)."""

    payload: Payload | None = None  # an idle robot carries nothing

    async def run(self) -> None:
        """Drive and dock; a failure is logged and leaves the robot where it stopped."""
        await self._phase("to_charger", detail="sent to its charger by an operator")
        await self._go_charge(NEVER_STOP)
