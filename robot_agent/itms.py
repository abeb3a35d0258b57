"""ITMS: one transport job split into sub-tasks and executed (paper 3.3.1, 3.3.2 a-f).

charger -> source station (grasp) -> destination station (place) -> charger, each leg over
the backbone (and through the elevator when the floors differ). Every phase is reported;
on a problem the remaining sub-tasks are dropped, the RRC is told why, and the robot drives
back to its charger. A plate left on the robot after its job ended is put down again by a
`PlateReturn` when the RRC sends `return_payload`.

Each task gets one `JobContext` from the agent (the job's map version, the robot's RMC and
navigator, the settings, the elevator handler and the event emitter) and passes it down;
nothing here reaches back into the agent.
"""

from __future__ import annotations

import contextlib
from collections.abc import Awaitable, Callable
from dataclasses import dataclass

from maps.index import BuildingIndex
from maps.routing import DriveLeg, NoRoute, RideLeg, Route, Router, nearest_node
from robot_agent.navigation import NavigationError, Navigator, Stopped
from robot_agent.protocol import JobEventKind, Payload, Phase, ProblemReason
from robot_agent.rmc import RmcClient, RmcConnectionError, RmcError
from robot_agent.settings import AgentSettings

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
    """What one job (or errand of the robot) runs with, handed down from the agent."""

    job_id: int | None
    map: MapContext
    nav: Navigator
    rmc: RmcClient
    settings: AgentSettings
    elevator: ElevatorRide
    charger: str | None
    emit: EmitEvent = no_events
    battery_percent: Callable[[], Awaitable[float]] | None = None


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

    async def _drive_to_station(self, station_id: str) -> None:
        route = self._route_to_station(station_id)
        await self._drive(route)
        found = self.ctx.index.station(station_id)
        assert found is not None
        await self.nav.turn_to(found[1].heading)

    async def _drive(self, route: Route) -> None:
        """Follow a route; around each ride the elevator handler drives entry <-> cabin.

        A leg into an elevator ends `..., entry, cabin`; the leg out of it starts
        `cabin, entry, ...` (maps.routing). The ITMS drives up to the entry point and from
        the exit point on; the handler does the rest (3.4).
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
                self.nav.check_stop()  # a cancel during the ride takes effect here
                if travel is not None:
                    await self._phase(travel)
                continue
            points = leg.points
            if k > 0 and isinstance(legs[k - 1], RideLeg):
                points = points[2:]  # out of the cabin already
            if k + 1 < len(legs) and isinstance(legs[k + 1], RideLeg):
                points = points[:-2]  # the handler aligns at the entry point itself
            if not points:
                continue
            last = k == len(legs) - 1
            tol = self.settings.station_tolerance_m if last else self.settings.waypoint_tolerance_m
            try:
                await self.nav.follow(points, tol)
            except NavigationError as exc:
                raise Problem("wrong_points", str(exc)) from None

    async def _arm(self, op: Callable[[], Awaitable[object]]) -> None:
        try:
            await op()
        except RmcError as exc:
            raise Problem("arm_failure", f"{exc.code}: {exc.message}") from None

    async def _return_home(self, after: str) -> None:
        """3.3.2 (e)-(f): back to the charger whatever happened before."""
        self.nav.should_stop = lambda: False  # the way home is never cancelled
        try:
            if self.charger is None:
                raise Problem("wrong_points", "the robot has no home charger")
            await self._phase("to_charger")
            await self._drive_to_station(self.charger)
            await self._phase("docking")
        except (Problem, Stopped) as exc:
            await self._event("problem", reason="lost", detail=f"could not return home: {exc}")


class Transport(Errand):
    """Executes one transport job on one robot."""

    def __init__(self, job: JobContext, source: str, destination: str) -> None:
        super().__init__(job)
        assert job.charger is not None and job.battery_percent is not None
        self.battery_percent = job.battery_percent
        self.charger: str = job.charger
        self.source = source
        self.destination = destination
        self.cancel_requested = False
        self.ended = False  # the final event is being sent: the robot is free
        self.nav.should_stop = lambda: self.cancel_requested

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
                await self._drive_to_station(station)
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
        await self._drive_to_station(self.charger)
        await self._phase("charging")
        while have < needed:
            self.nav.check_stop()
            await self.rmc.sleep(self.settings.charge_check_s)
            have = await self.battery_percent()
        if travel is not None:
            self.phase = travel

    async def _return_plate(self, why: str) -> None:
        """A plate must not ride home on the robot: put it back where it was grasped."""
        if not self.holding:
            return
        self.cancel_requested = False
        try:
            await self._phase("to_source", detail=f"returning the plate to {self.source}: {why}")
            await self._drive_to_station(self.source)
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
        self.nav.should_stop = lambda: False  # nothing cancels putting a plate down

    @property
    def payload(self) -> Payload | None:
        return Payload(job_id=self.job_id, station=self.station) if self.holding else None

    async def run(self) -> None:
        """Drive to the station, place, report `returned`, go home; never raises for failures."""
        try:
            await self._phase("to_source", detail=f"returning the plate to {self.station}")
            await self._drive_to_station(self.station)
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
