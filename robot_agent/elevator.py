"""Elevator handler (paper 3.4, Figure 7c).

One ride: hold the elevator lease from the RRC; at the entry point check and correct the
pose up to three times; make sure the car is empty (its controller's `OCCUPANTS`, where one
answers); find the entry button with the camera and press it; watch the door with the
ultrasonic sensor and press again while it stays closed; after failed tries use the
automated elevator controller (AEC) over TCP; enter and localize on the cabin landmark;
find and press the destination button (AEC as fallback); ride; leave on arrival. When all of
that fails the ITMS is told `elevator_failure` and the robot returns to its charger.

A cancel never stops the robot inside the cabin: it takes effect once the robot is out. The
lease ends only once the robot is out of the car; an agent that (re)starts inside a car
gets out first (`leave`), holding the lease while it does.

Everything a ride needs comes with its `JobContext` (the job's map, RMC, navigator, lease
port, stop token); the handler keeps only its own settings and the button finder. A button
seen nearer than the agent's `depth_min_m` (paper 4, Fig. 18c: depth works from 50 cm) is
not pressed: the robot backs off and looks again.
"""

from __future__ import annotations

import asyncio
import contextlib
import io
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from maps.model import Elevator
from maps.routing import RideLeg
from robot_agent.itms import ElevatorRide, JobContext, Problem, Report
from robot_agent.leases import Claim, LeaseTimeout
from robot_agent.localization import normalize_angle
from robot_agent.navigation import NavigationError
from robot_agent.rmc import ElevatorControllerClient, RmcConnectionError, RmcError
from robot_agent.settings import AgentSettings, controller_address
from robot_agent.vision.panel_profile import ReadingProfile, elevator_profile

log = logging.getLogger("labfleet.elevator")

Point = tuple[float, float]
XYZ = tuple[float, float, float]
# (PNG bytes, .npy depth bytes, floor label or None for the entry button, the panel's
# reading profile or None) -> arm-frame XYZ
ButtonFinder = Callable[[bytes, bytes, str | None, ReadingProfile | None], XYZ | None]


@dataclass(frozen=True)
class ElevatorSettings:
    pose_corrections: int = 3  # 3.4: correct the pose up to three times
    entry_tolerance_m: float = 0.015
    entry_check_m: float = 0.08  # the camera finds the button; this only keeps it in reach
    presses: int = 3  # presses (with door watching) before the AEC fallback
    door_open_m: float = 1.2  # sonar range above which the door counts as open
    door_wait_s: float = 20.0  # world seconds to watch the door after a press
    lease_wait_s: float = 600.0  # real seconds to wait for the lease
    arrival_wait_s: float = 120.0
    occupied_wait_s: float = 600.0  # world seconds to wait for an occupied car to empty
    occupied_poll_s: float = 1.0  # world seconds between OCCUPANTS questions
    # Backed off to this much beyond the minimum: small, since the entry point keeps the
    # button within the arm's reach (about 1 m) only a few centimetres further back.
    depth_backoff_margin_m: float = 0.04
    depth_backoffs: int = 2  # looks again after backing off, per press
    arm_reach_m: float = 1.0  # the arm's reach, horizontal from the robot centre


def heading(a: Point, b: Point) -> float:
    """Degrees from a towards b."""
    return math.degrees(math.atan2(b[1] - a[1], b[0] - a[0]))


async def open_controller(
    settings: AgentSettings, elevator: Elevator, timeout: float = 5.0
) -> ElevatorControllerClient | None:
    """A connection to the elevator's automated controller, or None (none, unreachable)."""
    address = controller_address(settings, elevator.id, elevator.controller)
    if address is None:
        return None
    client = ElevatorControllerClient()
    try:
        await client.connect(*address, timeout=timeout)
    except (OSError, RmcConnectionError) as exc:
        log.warning("elevator controller of %s unreachable: %s", elevator.id, exc)
        return None
    return client


class CarWatch:
    """Who is inside each car, from the elevators' controllers (`OCCUPANTS`).

    Connections are kept between questions; an unreachable controller is asked again after
    `retry_s`, one that does not know `OCCUPANTS` (a real AEC may not) never again.
    """

    def __init__(self, retry_s: float = 5.0, timeout_s: float = 0.5) -> None:
        self.retry_s = retry_s
        self.timeout_s = timeout_s
        self._clients: dict[str, ElevatorControllerClient] = {}
        self._next_try: dict[str, float] = {}
        self._unsupported: set[str] = set()

    async def occupants(self, elevator_id: str, address: tuple[str, int]) -> tuple[str, ...] | None:
        """The robots inside car `elevator_id` now, or None when its controller cannot say."""
        if elevator_id in self._unsupported or time.monotonic() < self._next_try.get(
            elevator_id, 0.0
        ):
            return None
        client = self._clients.get(elevator_id)
        try:
            if client is None:
                client = ElevatorControllerClient()
                await client.connect(*address, timeout=self.timeout_s)
                self._clients[elevator_id] = client
            found = await asyncio.wait_for(client.occupants(), self.timeout_s)
        except RmcError as exc:
            if exc.code in ("bad_request", "bad_reply"):
                self._unsupported.add(elevator_id)
            return None
        except (OSError, RmcConnectionError, TimeoutError):
            self._next_try[elevator_id] = time.monotonic() + self.retry_s
            await self._drop(elevator_id)
            return None
        return found.inside

    async def car_of(self, robot_id: str, controllers: dict[str, tuple[str, int]]) -> str | None:
        """The car whose controller lists `robot_id` inside (of elevator id -> address)."""
        for elevator_id, address in sorted(controllers.items()):
            inside = await self.occupants(elevator_id, address)
            if inside and robot_id in inside:
                return elevator_id
        return None

    async def close(self) -> None:
        for elevator_id in list(self._clients):
            await self._drop(elevator_id)

    async def _drop(self, elevator_id: str) -> None:
        client = self._clients.pop(elevator_id, None)
        if client is not None:
            await client.close()


def backoff_m(
    target: XYZ, depth_m: float, minimum_m: float, margin_m: float, reach_m: float
) -> float:
    """How far to back off from a button seen at `depth_m`, nearer than `minimum_m`: to
    `margin_m` beyond the minimum, or less where that would take the button (`target`, arm
    frame, x forward) out of the arm's reach: then to the middle of the distances at which
    the depth sensor reads it and the arm still reaches it."""
    wanted = minimum_m + margin_m - depth_m
    lateral = abs(target[1])
    if lateral >= reach_m:
        return wanted  # out of reach from anywhere straight back: nothing better to do
    least = minimum_m - depth_m  # for the depth sensor
    room = math.sqrt(reach_m**2 - lateral**2) - target[0]  # for the arm
    if least < room < wanted:
        return (least + room) / 2
    return wanted


def camera_depth(target: XYZ, camera_to_arm: np.ndarray) -> float:
    """The depth (camera z, metres) of an arm-frame point: the inverse of the calibration."""
    point = np.linalg.inv(camera_to_arm) @ np.array([*target, 1.0])
    return float(point[2])


def _default_camera_to_arm() -> np.ndarray:
    from robot_agent.vision.settings import default_settings

    return default_settings().camera_to_arm_matrix()


class ElevatorHandler(ElevatorRide):
    """Rides elevator legs (and gets out of a car) for the job it is handed."""

    def __init__(
        self,
        settings: ElevatorSettings | None = None,
        find: ButtonFinder | None = None,
        camera_to_arm: Callable[[], np.ndarray] = _default_camera_to_arm,
    ) -> None:
        self.settings = settings or ElevatorSettings()
        self.find = find or find_button
        self.camera_to_arm = camera_to_arm

    async def _acquire(self, job: JobContext, claim: Claim) -> None:
        try:
            await job.leases.acquire(claim, self.settings.lease_wait_s)
        except LeaseTimeout as exc:
            raise Problem("elevator_failure", str(exc)) from None

    # ------------------------------------------------------------- the ride

    async def ride(
        self,
        leg: RideLeg,
        job: JobContext,
        report: Report,
        entry: Point,
        cabin: Point,
        exit_point: Point,
    ) -> None:
        """From the entry point on `leg.from_floor` to the entry point on `leg.to_floor`."""
        elevator = job.map.index.elevators[leg.elevator_id]
        nav = job.nav
        await report("elevator_entry")
        await self._acquire(job, Claim(leg.elevator_id, job.job_id, leg.from_floor, leg.to_floor))
        aec: ElevatorControllerClient | None = None
        out = False
        try:
            await self._align(job, entry, cabin)
            aec = await open_controller(job.settings, elevator)
            await self._wait_until_empty(job, elevator, aec, report)
            await self._open_door(job, elevator, leg.from_floor, aec, report)
            job.stop.check()  # the last point a cancel stops the ride: 3.4, never in the cabin
            await self._hold_door(elevator, aec)
            await self._enter(job, cabin)
            await report("elevator_ride")
            try:
                await self._select_floor(job, elevator, leg.to_floor, aec, report)
            except Problem:
                out = await self._get_out(job, elevator, leg.from_floor, aec, entry, cabin)
                raise
            await self._wait_arrival(job, elevator, leg.to_floor, aec, exit_point, cabin)
            await self._hold_door(elevator, aec)
            try:
                await nav.drive_to(*exit_point, job.settings.waypoint_tolerance_m)
            except NavigationError as exc:
                raise Problem("elevator_failure", f"could not leave the cabin: {exc}") from None
            out = True
        finally:
            if aec is not None:
                await aec.close()
            if out or not await self._inside(job, elevator):
                await job.leases.release(leg.elevator_id)
            else:
                log.error("still inside the car of %s: keeping its lease until out", elevator.id)

    async def leave(self, job: JobContext, elevator: Elevator, floor: int) -> int:
        """Get out of the car the robot stands in (its agent restarted inside it).

        Hold the car's lease; open the door where the car is (the AEC, when it answers,
        says which floor that is and holds the door; else the cabin panel button of `floor`
        is pressed as on a ride); drive out to that floor's entry point; release the lease.
        Returns the floor the robot is out on; raises Problem while it is still inside.
        """
        nav = job.nav
        aec = await open_controller(job.settings, elevator)
        try:
            if aec is not None:
                with contextlib.suppress(RmcError, RmcConnectionError):
                    floor = (await aec.status()).floor
            await self._acquire(job, Claim(elevator.id, job.job_id, floor, floor))
            nav.floor_hint = floor
            entry = job.map.index.node(floor, elevator.entries.get(floor, ""))
            if entry is None:
                raise Problem("wrong_points", f"{elevator.id} has no entry point on floor {floor}")
            cabin_node = job.map.index.node(floor, elevator.cabins.get(floor, ""))
            pose = await nav.fix(job.settings.readings_per_fix)
            cabin = (cabin_node.x, cabin_node.y) if cabin_node else (pose.x, pose.y)
            log.info("in the car of %s on floor %d: getting out first", elevator.id, floor)
            if not await self._get_out(job, elevator, floor, aec, (entry.x, entry.y), cabin):
                raise Problem("elevator_failure", f"could not get out of {elevator.id}")
        finally:
            if aec is not None:
                await aec.close()
        await job.leases.release(elevator.id)
        return floor

    async def _hold_door(self, elevator: Elevator, aec: ElevatorControllerClient | None) -> None:
        """Keep the door open while the robot drives through, where a controller allows it."""
        if aec is not None:
            with contextlib.suppress(RmcError, RmcConnectionError):
                await aec.hold(elevator.door_time * 3)

    async def _inside(self, job: JobContext, elevator: Elevator) -> bool:
        """Whether the robot stands in the car now (it reads the cabin landmark); unsure: yes."""
        try:
            await job.nav.fix()
        except (NavigationError, RmcError, RmcConnectionError):
            return True
        return job.nav.landmark_id == elevator.cabin_landmark

    async def _get_out(
        self,
        job: JobContext,
        elevator: Elevator,
        floor: int,
        aec: ElevatorControllerClient | None,
        entry: Point,
        cabin: Point,
    ) -> bool:
        """Open the door at `floor`, where the car is, and drive out to `entry`; True if out.

        The AEC holds the door where it answers; else the panel button of `floor` is
        pressed (which opens the door of a car standing there), up to `presses` times.
        """
        nav = job.nav
        label = elevator.panel_label(floor)  # as the panel writes it (issue 18)
        for attempt in range(self.settings.presses):
            opened_by_aec = False
            if aec is not None:
                try:
                    await aec.call(floor)
                    await aec.hold(elevator.door_time * 3)
                    opened_by_aec = True
                except (RmcError, RmcConnectionError) as exc:
                    log.warning("AEC of %s: %s", elevator.id, exc)
            try:
                if not opened_by_aec:
                    await nav.drive_to(*cabin, job.settings.waypoint_tolerance_m)
                    pose = await nav.fix()
                    await nav.rotate(normalize_angle(heading(entry, cabin) - pose.theta))
                    if not await self._press(job, "panel", label, None, elevator_profile(elevator)):
                        continue
                await self._wait_arrival(
                    job, elevator, floor, aec, entry, cabin, wait_s=self.settings.door_wait_s
                )
                await self._hold_door(elevator, aec)
                await nav.drive_to(*entry, job.settings.waypoint_tolerance_m)
                return True
            except (Problem, NavigationError) as exc:
                log.warning("getting out of %s, try %d: %s", elevator.id, attempt + 1, exc)
        log.error("stuck in the cabin of %s on floor %d", elevator.id, floor)
        return False

    async def _wait_until_empty(
        self,
        job: JobContext,
        elevator: Elevator,
        aec: ElevatorControllerClient | None,
        report: Report,
    ) -> None:
        """Defence in depth: never drive into a car another robot is in (the RRC should
        never grant one). Waits, asking the controller, until the car is empty."""
        if aec is None:
            return
        robot_id = job.settings.robot_id
        started = await job.rmc.clock()
        reported: tuple[str, ...] = ()
        while True:
            try:
                others = tuple(r for r in (await aec.occupants()).inside if r != robot_id)
            except (RmcError, RmcConnectionError):
                return  # the controller cannot say (a real AEC may not know OCCUPANTS)
            if not others:
                if reported:
                    log.info("the car of %s is empty now", elevator.id)
                return
            if others != reported:
                reported = others
                log.warning(
                    "car %s was granted but holds %s: waiting until it is empty",
                    elevator.id,
                    ", ".join(others),
                )
                await report(
                    "elevator_entry",
                    detail=f"waiting: the car of {elevator.id} holds {', '.join(others)}",
                )
            if await job.rmc.clock() - started > self.settings.occupied_wait_s:
                raise Problem(
                    "elevator_failure", f"the car of {elevator.id} stayed occupied by {others}"
                )
            await job.rmc.sleep(self.settings.occupied_poll_s)

    async def _align(self, job: JobContext, entry: Point, cabin: Point) -> None:
        """3.4 (1): check the pose at the entry point and correct it up to three times."""
        nav = job.nav
        facing = heading(entry, cabin)
        for _ in range(self.settings.pose_corrections):
            try:
                pose = await nav.drive_to(
                    *entry, self.settings.entry_tolerance_m, readings=3, stop=job.stop
                )
            except NavigationError as exc:
                log.warning("pose correction at the entry point failed: %s", exc)
                continue
            if abs(normalize_angle(facing - pose.theta)) > 1.0:
                await nav.rotate(normalize_angle(facing - pose.theta))
            pose = await nav.fix(3)
            off = math.dist((pose.x, pose.y), entry)
            if off <= self.settings.entry_check_m:
                return
            log.warning(
                "entry point check: %.3f m off (%s)", off, "inferred" if pose.inferred else pose
            )
        raise Problem("elevator_failure", "could not reach the elevator entry point (PAE)")

    async def _door_open(self, job: JobContext) -> bool:
        return await job.rmc.sonar() > self.settings.door_open_m

    async def _watch_door(self, job: JobContext, world_seconds: float) -> bool:
        """Watch the door with the ultrasonic sensor for up to `world_seconds`."""
        clock = job.rmc
        started = await clock.clock()
        while await clock.clock() - started < world_seconds:
            if await self._door_open(job):
                return True
            await asyncio.sleep(0.02)
        return False

    async def _open_door(
        self,
        job: JobContext,
        elevator: Elevator,
        floor: int,
        aec: ElevatorControllerClient | None,
        report: Report,
    ) -> None:
        """Press the entry button until the door opens; then the AEC; else fail (PBE)."""
        if await self._door_open(job):
            return
        for attempt in range(self.settings.presses):
            pressed = await self._press(job, "entry", None, report)
            log.info("entry button press %d: %s", attempt + 1, pressed)
            if pressed and await self._watch_door(job, self.settings.door_wait_s):
                return
        if aec is not None:
            await report(
                "elevator_entry",
                detail=f"entry button: door still closed after {self.settings.presses} presses; "
                "calling the car through the elevator controller (AEC)",
            )
            try:
                await aec.call(floor)
                await aec.hold(elevator.door_time * 3)
            except (RmcError, RmcConnectionError) as exc:
                log.warning("AEC call failed: %s", exc)
            else:
                if await self._watch_door(job, self.settings.door_wait_s * 3):
                    return
        raise Problem("elevator_failure", f"the door of {elevator.id} did not open (PBE, AEC)")

    async def _enter(self, job: JobContext, cabin: Point) -> None:
        try:
            await job.nav.drive_to(*cabin, job.settings.waypoint_tolerance_m)
        except NavigationError as exc:
            raise Problem("elevator_failure", f"could not enter the cabin: {exc}") from None

    async def _select_floor(
        self,
        job: JobContext,
        elevator: Elevator,
        floor: int,
        aec: ElevatorControllerClient | None,
        report: Report,
    ) -> None:
        label = elevator.panel_label(floor)  # issue 18: the label from the panel profile
        # issue 18 (vision): look again from closer / aside before the paper's retries
        from robot_agent.vision.look_again import press_floor_button

        if await press_floor_button(
            job.rmc,
            job.nav,
            elevator,
            floor,
            errors=(RmcError, NavigationError),
            # Too near for good depth: back off and read it again before pressing.
            backed_off=lambda xyz: self._backed_off(job, xyz, "panel", report),
            backoffs=self.settings.depth_backoffs,
            min_depth_m=job.settings.depth_min_m,
        ):
            return
        for _ in range(self.settings.presses):
            if await self._press(job, "panel", label, report, elevator_profile(elevator)):
                return
        if aec is not None:
            await report(
                "elevator_ride",
                detail=f"panel button {label!r} not pressed; sending the car through the AEC",
            )
            with contextlib.suppress(RmcError, RmcConnectionError):
                await aec.goto(floor)
                return
        raise Problem("elevator_failure", f"could not select floor {label} in {elevator.id}")

    async def _wait_arrival(
        self,
        job: JobContext,
        elevator: Elevator,
        floor: int,
        aec: ElevatorControllerClient | None,
        exit_point: Point,
        cabin: Point,
        wait_s: float | None = None,
    ) -> None:
        """Turn to the door and wait for it to open on `floor`."""
        nav, rmc = job.nav, job.rmc
        pose = await nav.fix()
        await nav.rotate(normalize_angle(heading(cabin, exit_point) - pose.theta))
        started = await rmc.clock()
        while await rmc.clock() - started < (wait_s or self.settings.arrival_wait_s):
            car_floor = None
            if aec is not None:
                with contextlib.suppress(RmcError, RmcConnectionError):
                    car = await aec.status()
                    car_floor = car.floor
                    if car.floor == floor and not car.moving and car.door == "closed":
                        # Arrived, but the door shut before the robot saw it open.
                        await aec.hold(elevator.door_time * 3)
            if (car_floor is None or car_floor == floor) and await self._door_open(job):
                nav.floor_hint = floor
                await self._fix_on_cabin(job, elevator, floor)
                return
            await asyncio.sleep(0.02)
        raise Problem("elevator_failure", f"{elevator.id} did not arrive at floor {floor}")

    async def _fix_on_cabin(self, job: JobContext, elevator: Elevator, floor: int) -> None:
        """Localize on the cabin landmark on `floor` (3.4). The sensor's line may still be of
        the moment before the car arrived (a dead zone): ask again for a few tenths of a
        second rather than drive out on the other floor's pose."""
        nav = job.nav
        for _ in range(10):
            with contextlib.suppress(NavigationError):
                pose = await nav.fix()
                if nav.landmark_id == elevator.cabin_landmark and pose.floor == floor:
                    return
            await job.rmc.sleep(0.1)
        log.warning("no cabin landmark reading on floor %d in %s", floor, elevator.id)

    async def _press(
        self,
        job: JobContext,
        camera: str,
        label: str | None,
        report: Report | None,
        profile: ReadingProfile | None = None,
    ) -> bool:
        """Find a button in a camera frame and press it; False when not found or missed.
        Floor buttons are read with the elevator's panel `profile` where it has one.

        A button nearer than `depth_min_m` is not pressed on that XYZ: the robot backs off
        to `depth_min_m + depth_backoff_margin_m` and looks again (`depth_backoffs` times).
        """
        rmc = job.rmc
        for _ in range(self.settings.depth_backoffs + 1):
            try:
                png, depth_npy = await rmc.camera(camera)
            except RmcError as exc:
                log.warning("camera %s: %s", camera, exc)
                return False
            # Off the loop: reading a panel takes up to a second (the first, loading the OCR
            # models, several), and the state reports that are the robot's heartbeat go on.
            target = await asyncio.to_thread(self.find, png, depth_npy, label, profile)
            if target is None:
                return False
            if await self._backed_off(job, target, camera, report):
                continue
            try:
                await rmc.arm_press(*target)
            except RmcError as exc:
                log.info("press missed: %s", exc.message)
                return False
            return True
        return False

    async def _backed_off(
        self, job: JobContext, target: XYZ, camera: str, report: Report | None
    ) -> bool:
        """Whether `target` (arm frame) is nearer than the depth sensor works (paper 4, Fig.
        18c): then the robot has backed off (`backoff_m`), reported why, and must look again."""
        minimum = job.settings.depth_min_m
        depth = camera_depth(target, self.camera_to_arm())
        if depth >= minimum:
            return False
        metres = backoff_m(
            target,
            depth,
            minimum,
            self.settings.depth_backoff_margin_m,
            self.settings.arm_reach_m,
        )
        detail = (
            f"{camera} button: depth {depth:.3f} m is below the {minimum:.3f} m the depth "
            f"sensor needs; backing off {metres:.2f} m and looking again"
        )
        log.warning(detail)
        if report is not None:
            phase = "elevator_entry" if camera == "entry" else "elevator_ride"
            await report(phase, detail=detail)
        try:
            await job.nav.move(-metres)
        except NavigationError as exc:
            log.warning("backing off failed: %s", exc)
        return True


def find_button(
    png: bytes, depth_npy: bytes, label: str | None, profile: ReadingProfile | None = None
) -> tuple[float, float, float] | None:
    """Arm-frame position of the entry button (label None) or of the `label` floor button."""
    import cv2

    from robot_agent.vision import buttons

    bgr = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    depth = np.load(io.BytesIO(depth_npy), allow_pickle=False)
    if bgr is None:
        return None
    found = (
        buttons.entry_button_xyz(bgr, depth)
        if label is None
        else buttons.floor_button_xyz(bgr, depth, label, profile=profile)
    )
    return None if found is None else (float(found[0]), float(found[1]), float(found[2]))
