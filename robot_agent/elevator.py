"""Elevator handler (paper 3.4, Figure 7c).

One ride: hold the elevator lease from the RRC; at the entry point check and correct the
pose up to three times; find the entry button with the camera and press it; watch the door
with the ultrasonic sensor and press again while it stays closed; after failed tries use
the automated elevator controller (AEC) over TCP; enter and localize on the cabin landmark;
find and press the destination button (AEC as fallback); ride; leave on arrival. When all of
that fails the ITMS is told `elevator_failure` and the robot returns to its charger.

A cancel never stops the robot inside the cabin: it takes effect once the robot is out.
"""

from __future__ import annotations

import asyncio
import contextlib
import io
import logging
import math
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from maps.model import Elevator
from maps.routing import RideLeg
from robot_agent import protocol as p
from robot_agent.itms import ElevatorRide, Problem
from robot_agent.localization import normalize_angle
from robot_agent.navigation import NavigationError
from robot_agent.rmc import ElevatorControllerClient, RmcConnectionError, RmcError
from robot_agent.settings import controller_address

if TYPE_CHECKING:
    from robot_agent.agent import RobotAgent

log = logging.getLogger("labfleet.elevator")

Point = tuple[float, float]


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


class ElevatorHandler(ElevatorRide):
    """Rides elevator legs for the robot of `agent`."""

    def __init__(self, agent: RobotAgent, settings: ElevatorSettings | None = None) -> None:
        self.agent = agent
        self.settings = settings or ElevatorSettings()
        self._granted: dict[str, asyncio.Event] = {}
        self.queue_position: dict[str, int] = {}
        self.held: str | None = None

    # ------------------------------------------------------------- lease (RRC)

    async def on_lease_granted(self, message: p.LeaseGranted) -> None:
        self._granted.setdefault(message.elevator_id, asyncio.Event()).set()

    async def on_lease_queued(self, message: p.LeaseQueued) -> None:
        self.queue_position[message.elevator_id] = message.position

    async def _acquire(self, leg: RideLeg, job_id: int) -> None:
        event = self._granted.setdefault(leg.elevator_id, asyncio.Event())
        event.clear()
        request = p.LeaseRequest(
            seq=self.agent.next_seq(),
            elevator_id=leg.elevator_id,
            job_id=job_id,
            from_floor=leg.from_floor,
            to_floor=leg.to_floor,
        )
        deadline = asyncio.get_running_loop().time() + self.settings.lease_wait_s
        # The request is soft (a lease dies with the connection), so ask again after a reconnect.
        while not event.is_set():
            await self.agent.connected.wait()
            await self.agent.send(request)
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(event.wait(), timeout=5.0)
            if asyncio.get_running_loop().time() > deadline:
                raise Problem("elevator_failure", f"no lease for {leg.elevator_id} in time")
        self.held = leg.elevator_id

    async def _release(self, elevator_id: str) -> None:
        self.held = None
        await self.agent.send(p.LeaseRelease(seq=self.agent.next_seq(), elevator_id=elevator_id))

    # ------------------------------------------------------------- the ride

    async def ride(
        self,
        leg: RideLeg,
        job_id: int,
        report: Callable[..., Awaitable[None]],
        entry: Point,
        cabin: Point,
        exit_point: Point,
    ) -> None:
        """From the entry point on `leg.from_floor` to the entry point on `leg.to_floor`."""
        ctx = self.agent.current_map
        assert ctx is not None and self.agent.nav is not None
        elevator = ctx.index.elevators[leg.elevator_id]
        nav = self.agent.nav
        await report("elevator_entry")
        await self._acquire(leg, job_id)
        stop = nav.should_stop
        aec: ElevatorControllerClient | None = None
        try:
            await self._align(entry, cabin)
            aec = await self._controller(elevator)
            await self._open_door(elevator, leg.from_floor, aec, report)
            nav.should_stop = lambda: False  # 3.4: never stop inside the cabin
            await self._hold_door(elevator, aec)
            await self._enter(cabin)
            await report("elevator_ride")
            try:
                await self._select_floor(elevator, leg.to_floor, aec, report)
            except Problem:
                await self._leave_cabin(elevator, leg.from_floor, aec, entry, cabin)
                raise
            await self._wait_arrival(elevator, leg.to_floor, aec, exit_point, cabin)
            await self._hold_door(elevator, aec)
            await nav.drive_to(*exit_point, self.agent.settings.waypoint_tolerance_m)
        finally:
            nav.should_stop = stop
            await self._release(leg.elevator_id)
            if aec is not None:
                await aec.close()

    async def _hold_door(self, elevator: Elevator, aec: ElevatorControllerClient | None) -> None:
        """Keep the door open while the robot drives through, where a controller allows it."""
        if aec is not None:
            with contextlib.suppress(RmcError, RmcConnectionError):
                await aec.hold(elevator.door_time * 3)

    async def _leave_cabin(
        self,
        elevator: Elevator,
        floor: int,
        aec: ElevatorControllerClient | None,
        entry: Point,
        cabin: Point,
    ) -> None:
        """The ride cannot go on: get out where the robot came in, so it can go home."""
        await self._hold_door(elevator, aec)
        try:
            await self._wait_arrival(elevator, floor, aec, entry, cabin)
            await self.agent.nav.drive_to(*entry, self.agent.settings.waypoint_tolerance_m)
        except (Problem, NavigationError) as exc:
            log.error("stuck in the cabin of %s: %s", elevator.id, exc)

    async def _align(self, entry: Point, cabin: Point) -> None:
        """3.4 (1): check the pose at the entry point and correct it up to three times."""
        nav = self.agent.nav
        assert nav is not None
        heading = math.degrees(math.atan2(cabin[1] - entry[1], cabin[0] - entry[0]))
        for _ in range(self.settings.pose_corrections):
            try:
                pose = await nav.drive_to(*entry, self.settings.entry_tolerance_m, readings=3)
            except NavigationError as exc:
                log.warning("pose correction at the entry point failed: %s", exc)
                continue
            if abs(normalize_angle(heading - pose.theta)) > 1.0:
                await nav.rotate(normalize_angle(heading - pose.theta))
            pose = await nav.fix(3)
            off = math.dist((pose.x, pose.y), entry)
            if off <= self.settings.entry_check_m:
                return
            log.warning(
                "entry point check: %.3f m off (%s)", off, "inferred" if pose.inferred else pose
            )
        raise Problem("elevator_failure", "could not reach the elevator entry point (PAE)")

    async def _controller(self, elevator: Elevator) -> ElevatorControllerClient | None:
        address = controller_address(self.agent.settings, elevator.id, elevator.controller)
        if address is None:
            return None
        client = ElevatorControllerClient()
        try:
            await client.connect(*address)
        except (OSError, RmcConnectionError) as exc:
            log.warning("elevator controller %s unreachable: %s", elevator.controller, exc)
            return None
        return client

    async def _door_open(self) -> bool:
        return await self.agent.rmc.sonar() > self.settings.door_open_m

    async def _watch_door(self, world_seconds: float) -> bool:
        """Watch the door with the ultrasonic sensor for up to `world_seconds`."""
        clock = self.agent.rmc
        started = await clock.clock()
        while await clock.clock() - started < world_seconds:
            if await self._door_open():
                return True
            await asyncio.sleep(0.02)
        return False

    async def _open_door(
        self,
        elevator: Elevator,
        floor: int,
        aec: ElevatorControllerClient | None,
        report: Callable[..., Awaitable[None]],
    ) -> None:
        """Press the entry button until the door opens; then the AEC; else fail (PBE)."""
        if await self._door_open():
            return
        for attempt in range(self.settings.presses):
            pressed = await self._press("entry", None)
            log.info("entry button press %d: %s", attempt + 1, pressed)
            if pressed and await self._watch_door(self.settings.door_wait_s):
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
                if await self._watch_door(self.settings.door_wait_s * 3):
                    return
        raise Problem("elevator_failure", f"the door of {elevator.id} did not open (PBE, AEC)")

    async def _enter(self, cabin: Point) -> None:
        nav = self.agent.nav
        assert nav is not None
        try:
            await nav.drive_to(*cabin, self.agent.settings.waypoint_tolerance_m)
        except NavigationError as exc:
            raise Problem("elevator_failure", f"could not enter the cabin: {exc}") from None

    async def _select_floor(
        self,
        elevator: Elevator,
        floor: int,
        aec: ElevatorControllerClient | None,
        report: Callable[..., Awaitable[None]],
    ) -> None:
        label = elevator.button_labels.get(floor, str(floor))
        for _ in range(self.settings.presses):
            if await self._press("panel", label):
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
        elevator: Elevator,
        floor: int,
        aec: ElevatorControllerClient | None,
        exit_point: Point,
        cabin: Point,
    ) -> None:
        """Turn to the door and wait for it to open on `floor`."""
        nav = self.agent.nav
        assert nav is not None
        pose = await nav.fix()
        heading = math.degrees(math.atan2(exit_point[1] - cabin[1], exit_point[0] - cabin[0]))
        await nav.rotate(normalize_angle(heading - pose.theta))
        started = await self.agent.rmc.clock()
        while await self.agent.rmc.clock() - started < self.settings.arrival_wait_s:
            car_floor = None
            if aec is not None:
                with contextlib.suppress(RmcError, RmcConnectionError):
                    car = await aec.status()
                    car_floor = car.floor
                    if car.floor == floor and not car.moving and car.door == "closed":
                        # Arrived, but the door shut before the robot saw it open.
                        await aec.hold(elevator.door_time * 3)
            if (car_floor is None or car_floor == floor) and await self._door_open():
                nav.floor_hint = floor
                await nav.fix()
                return
            await asyncio.sleep(0.02)
        raise Problem("elevator_failure", f"{elevator.id} did not arrive at floor {floor}")

    async def _press(self, camera: str, label: str | None) -> bool:
        """Find a button in a camera frame and press it; False when not found or missed."""
        rmc = self.agent.rmc
        try:
            png, depth_npy = await rmc.camera(camera)
        except RmcError as exc:
            log.warning("camera %s: %s", camera, exc)
            return False
        target = find_button(png, depth_npy, label)
        if target is None:
            return False
        try:
            await rmc.arm_press(*target)
        except RmcError as exc:
            log.info("press missed: %s", exc.message)
            return False
        return True


def find_button(
    png: bytes, depth_npy: bytes, label: str | None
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
        else buttons.floor_button_xyz(bgr, depth, label)
    )
    return None if found is None else (float(found[0]), float(found[1]), float(found[2]))
