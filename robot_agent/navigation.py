"""Driving along planned points with StarGazer fixes (paper 3.2-3.3).

The robot's onboard computer only drives straight and turns; the agent closes the loop:
fix the pose from ceiling landmarks, turn towards the next point, drive at most one step,
fix again. Between fixes the pose is dead-reckoned from the commanded motion; a pose with
no landmark in view is reported as inferred.

A reading whose landmark is not in the map is resolved from the last landmark seen and the
next one on the planned route (3.2): the candidate whose pose agrees with dead reckoning is
taken, else the robot dead-reckons; either way the pose is marked inferred and names the
unknown ID, and `on_unknown_landmark` hears of each such ID once per map.

Whether to stop is a `StopToken` handed in by the work that drives (a job's cancel); the
navigator owns no policy about it.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import itertools
import logging
import math
from collections.abc import Awaitable, Callable, Iterator
from dataclasses import dataclass

from maps.refine import PairReading
from robot_agent.localization import Localizer, normalize_angle
from robot_agent.protocol import Pose
from robot_agent.rmc import RmcClient, RmcError
from robot_agent.settings import AgentSettings
from robot_agent.stargazer import StarGazerSource

log = logging.getLogger("labfleet.navigation")

Point = tuple[float, float]


class Stopped(Exception):
    """Raised between steps when the job must stop (cancel or problem elsewhere)."""


class NavigationError(Exception):
    """The robot could not reach a point (blocked, lost, or out of attempts)."""


class StopToken:
    """Whether the work holding it must stop at the next safe point (a job's cancel).

    `shielded()` marks a stretch where no stop may happen (inside the elevator cabin, the way
    home); a request made meanwhile takes effect at the first check after it.
    """

    def __init__(self) -> None:
        self.requested = False
        self._shields = 0

    def request(self) -> None:
        """Ask the work to stop at its next check."""
        self.requested = True

    def clear(self) -> None:
        """Forget a request (the work stopped and goes on with something else)."""
        self.requested = False

    @contextlib.contextmanager
    def shielded(self) -> Iterator[None]:
        """No `check` raises inside this block."""
        self._shields += 1
        try:
            yield
        finally:
            self._shields -= 1

    def check(self) -> None:
        """Raise Stopped when a stop is requested and nothing shields it."""
        if self.requested and self._shields == 0:
            raise Stopped()


NEVER_STOP = StopToken()
MAX_REVERSE_CORRECTION_DEG = (
    20.0  # steering while backing onto a charger  # for drives nothing may stop (never requested)
)


@dataclass
class SensorStats:
    """What the localization could not use; reported with the robot's state."""

    dead_zones: int = 0
    garbage_lines: int = 0
    unknown_ids: int = 0
    inferred: int = 0


UnknownLandmark = Callable[[int, Pose], Awaitable[None]]


async def _ignore_unknown(_landmark_id: int, _pose: Pose) -> None:
    return None


def landmarks_along(
    localizer: Localizer, floor: int, points: list[Point], view_m: float
) -> list[int]:
    """The map's landmarks of `floor` within `view_m` of the polyline, in driving order.

    These are the landmarks the robot expects to pass under (the "next landmark" of 3.2).
    """
    found: list[tuple[float, int]] = []
    travelled = 0.0
    segments = list(itertools.pairwise(points)) or [(points[0], points[0])]
    for placed in localizer.index.landmarks.values():
        if placed.floor != floor:
            continue
        best: tuple[float, float] | None = None  # (distance, arc length)
        travelled = 0.0
        for (ax, ay), (bx, by) in segments:
            length = math.hypot(bx - ax, by - ay)
            t = 0.0
            if length > 0:
                t = ((placed.x - ax) * (bx - ax) + (placed.y - ay) * (by - ay)) / length**2
                t = min(1.0, max(0.0, t))
            d = math.hypot(ax + t * (bx - ax) - placed.x, ay + t * (by - ay) - placed.y)
            if best is None or d < best[0]:
                best = (d, travelled + t * length)
            travelled += length
        if best is not None and best[0] <= view_m:
            found.append((best[1], placed.landmark.id))
    return [landmark_id for _, landmark_id in sorted(found)]


class Navigator:
    """Closed-loop driving of one robot; owns the robot's pose estimate."""

    def __init__(
        self,
        rmc: RmcClient,
        localizer: Localizer,
        settings: AgentSettings,
        pose: Pose | None = None,
        on_unknown_landmark: UnknownLandmark = _ignore_unknown,
        stargazer: StarGazerSource | None = None,
    ) -> None:
        self.rmc = rmc
        # The sensor's lines: from a serial port of the robot's PC, else through the RMC.
        self.stargazer: StarGazerSource = stargazer or rmc
        self.localizer = localizer
        self.settings = settings
        self.pose = pose
        self.stats = SensorStats()
        self.floor_hint: int | None = pose.floor if pose else None
        # StarGazer ID of the landmark overhead at the last fix, known to the map or not
        # (a cabin landmark says which car the robot stands in); None under no landmark.
        self.landmark_id: int | None = None
        # The landmarks the route being driven passes under, in order (3.2's "next").
        self.planned: list[int] = []
        self.last_landmark: int | None = None  # the last landmark of the map read
        self.on_unknown_landmark = on_unknown_landmark
        self._reported: set[tuple[int, int]] = set()  # (id(index), landmark id)
        # Robot-assisted survey (maps.refine): the last fix's landmark and robot - landmark
        # vector (floor axes), the odometry since, and the offsets read between landmarks.
        self._anchor: tuple[int, int, float, float] | None = None  # floor, id, dx, dy
        self._odometry = (0.0, 0.0, 0.0)  # dx, dy, metres driven since the last fix
        self.survey: collections.deque[PairReading] = collections.deque(maxlen=10_000)
        # An operator's pause: set while the robot may move. Every turn and step waits for
        # it, so a paused robot stops after the step it is in and goes on from there.
        self.moving_allowed = asyncio.Event()
        self.moving_allowed.set()

    @property
    def paused(self) -> bool:
        return not self.moving_allowed.is_set()

    def pause(self) -> None:
        """Hold the robot after its current turn or step (whatever drives it)."""
        self.moving_allowed.clear()

    def resume(self) -> None:
        """Let the robot move again: the work that was driving it goes on."""
        self.moving_allowed.set()

    def use_map(self, localizer: Localizer) -> None:
        """Localize on another map version from now on (a job's own map)."""
        if localizer.index is not self.localizer.index:
            self.localizer = localizer
            self.planned = []
            self._anchor = None
            self.survey.clear()  # read on the other version's landmarks

    def planned_next(self) -> int | None:
        """The landmark after the last one read on the planned route (or the first one)."""
        if not self.planned:
            return None
        if self.last_landmark in self.planned:
            k = self.planned.index(self.last_landmark)
            return self.planned[k + 1] if k + 1 < len(self.planned) else None
        return self.planned[0]

    async def fix(self, readings: int = 1) -> Pose:
        """Fix the pose from up to `readings` StarGazer lines (averaged); dead-reckon otherwise.

        Of several landmarks in view the nearest one the map knows is used (multi-ID
        firmware). An unknown ID is resolved as 3.2 says (see the module's docstring).
        Raises NavigationError when there is neither a reading nor a previous pose.
        """
        poses: list[Pose] = []
        unknown: int | None = None
        gate = self.settings.inference_gate_m
        for _ in range(readings * 3):
            if len(poses) >= readings:
                break
            line = await self.stargazer.stargazer_line()
            result = self.localizer.update(
                line, self.floor_hint, self.planned_next(), expected=self.pose, gate_m=gate
            )
            if result.status == "garbage":
                self.stats.garbage_lines += 1
                continue
            if result.status == "dead_zone":
                self.stats.dead_zones += 1
                self.landmark_id = None
                break  # nothing overhead: asking again at the same spot will not help
            nearest = min(result.readings, key=lambda r: r.x * r.x + r.y * r.y)
            self.landmark_id = nearest.landmark_id
            if result.status == "ok":
                assert result.pose is not None
                poses.append(result.pose)
                self.last_landmark = result.pose.landmark
                continue
            self.stats.unknown_ids += 1
            unknown = nearest.landmark_id
            if result.status == "inferred":
                assert result.pose is not None
                self.stats.inferred += 1
                poses.append(result.pose.model_copy(update={"unknown_landmark": unknown}))
            else:
                break  # not in the map and no candidate fits: dead-reckon from the last fix
        if poses:
            self.pose = _mean_pose(poses)
            self.floor_hint = self.pose.floor
            if not self.pose.inferred and len({p.landmark for p in poses}) == 1:
                self._survey_fix(self.pose)
        elif self.pose is not None:
            self.pose = self.pose.model_copy(update={"inferred": True, "unknown_landmark": unknown})
        else:
            raise NavigationError("no landmark in view and no previous pose: the robot is lost")
        if unknown is not None:
            await self._unknown(unknown, self.pose)
        return self.pose

    def _survey_fix(self, pose: Pose) -> None:
        """Keep the offset from the last fix's landmark to this one (maps.refine): both
        robot - landmark vectors come from readings, the step between them from odometry."""
        landmark = pose.landmark
        placed = self.localizer.index.landmark(landmark) if landmark is not None else None
        odo_x, odo_y, driven = self._odometry
        self._odometry = (0.0, 0.0, 0.0)
        if placed is None or placed.floor != pose.floor:  # a cabin landmark moves
            self._anchor = None
            return
        here = (pose.floor, placed.landmark.id, pose.x - placed.x, pose.y - placed.y)
        last, self._anchor = self._anchor, here
        if last is None or last[0] != here[0] or last[1] == here[1]:
            return
        if driven > self.settings.survey_max_odometry_m:
            return
        self.survey.append(
            PairReading(
                floor=here[0],
                from_id=last[1],
                to_id=here[1],
                dx=last[2] + odo_x - here[2],
                dy=last[3] + odo_y - here[3],
            )
        )

    async def _unknown(self, landmark_id: int, pose: Pose) -> None:
        key = (id(self.localizer.index), landmark_id)
        if key in self._reported or self.localizer.index.cabin_elevator(landmark_id):
            return
        self._reported.add(key)
        log.warning("landmark %d seen but not in the map (pose inferred)", landmark_id)
        await self.on_unknown_landmark(landmark_id, pose)

    async def rotate(self, degrees: float) -> None:
        await self.moving_allowed.wait()
        turned = await self.rmc.rotate(degrees)
        if self.pose is not None:
            theta = normalize_angle(self.pose.theta + turned)
            self.pose = self.pose.model_copy(update={"theta": theta})

    async def move(self, metres: float) -> None:
        """Drive straight (negative: backwards) and dead-reckon the pose.

        A blocked move (a wall, a shut door) is a NavigationError: doors on the route are
        opened before the robot reaches them (robot_agent.doors), not after a bump.
        """
        await self.moving_allowed.wait()
        try:
            moved = await self.rmc.move(metres, self.settings.drive_speed)
        except RmcError as exc:
            raise NavigationError(f"{exc.code}: {exc.message}") from None
        if self.pose is not None:
            t = math.radians(self.pose.theta)
            step = (moved * math.cos(t), moved * math.sin(t))
            self.pose = self.pose.model_copy(
                update={"x": self.pose.x + step[0], "y": self.pose.y + step[1]}
            )
            odo_x, odo_y, driven = self._odometry
            self._odometry = (odo_x + step[0], odo_y + step[1], driven + abs(moved))

    async def drive_to(
        self,
        x: float,
        y: float,
        tolerance: float,
        readings: int = 1,
        stop: StopToken = NEVER_STOP,
    ) -> Pose:
        """Drive until the fixed pose is within `tolerance` metres of (x, y).

        `stop` is checked before every step (raises Stopped); NavigationError after 60 steps.
        """
        for _ in range(60):
            stop.check()
            pose = await self.fix(readings)
            dx, dy = x - pose.x, y - pose.y
            distance = math.hypot(dx, dy)
            if distance <= tolerance:
                return pose
            turn = normalize_angle(math.degrees(math.atan2(dy, dx)) - pose.theta)
            direction = 1.0
            if abs(turn) > 100 and distance < 0.3:
                # Overshot a little: back up instead of turning round.
                turn = normalize_angle(turn - 180)
                direction = -1.0
            if abs(turn) > self.settings.heading_tolerance_deg:
                await self.rotate(turn)
            await self.move(direction * min(distance, self.settings.max_step_m))
        raise NavigationError(
            f"could not reach ({x:.2f}, {y:.2f}) after 60 steps; last fix {pose.x:.2f}, "
            f"{pose.y:.2f} ({'inferred' if pose.inferred else pose.landmark})"
        )

    async def reverse_to(self, x: float, y: float, tolerance: float) -> Pose:
        """Back up onto (x, y), correcting the heading by StarGazer before every step.

        The robot's back points at the target after each correction (docking, paper 4).
        NavigationError after 30 steps.
        """
        readings = 1
        for _ in range(30):
            pose = await self.fix(readings)
            dx, dy = x - pose.x, y - pose.y
            distance = math.hypot(dx, dy)
            if distance <= tolerance:
                return pose
            if distance < 0.2:  # the last steps: averaged fixes, as at a station
                readings = self.settings.readings_per_fix
            turn = normalize_angle(math.degrees(math.atan2(dy, dx)) - 180.0 - pose.theta)
            if abs(turn) > 90:  # the target is ahead (overshot): drive forward to it
                turn = normalize_angle(turn - 180.0)
                step = min(distance, self.settings.max_step_m)
            else:
                step = -min(distance, self.settings.max_step_m)
            # Small corrections only: the robot keeps (about) the heading it docks with.
            turn = max(-MAX_REVERSE_CORRECTION_DEG, min(MAX_REVERSE_CORRECTION_DEG, turn))
            if abs(turn) > self.settings.heading_tolerance_deg and distance > tolerance * 2:
                await self.rotate(turn)
            await self.move(step)
        raise NavigationError(f"could not reverse onto ({x:.2f}, {y:.2f}) in 30 steps")

    async def turn_to(self, heading: float) -> None:
        pose = await self.fix()
        turn = normalize_angle(heading - pose.theta)
        if abs(turn) > self.settings.heading_tolerance_deg:
            await self.rotate(turn)

    async def follow(
        self, points: list[Point], final_tolerance: float, stop: StopToken = NEVER_STOP
    ) -> Pose:
        """Drive through `points` in order; the last one with `final_tolerance`.

        The landmarks along the points become the plan that unknown IDs are resolved by.
        """
        pose = self.pose
        if points and pose is not None:
            self.planned = landmarks_along(
                self.localizer,
                pose.floor,
                [(pose.x, pose.y), *points],
                self.settings.landmark_view_m,
            )
        for k, (x, y) in enumerate(points):
            last = k == len(points) - 1
            tol = final_tolerance if last else self.settings.waypoint_tolerance_m
            readings = self.settings.readings_per_fix if last else 1
            pose = await self.drive_to(x, y, tol, readings, stop)
        if pose is None:
            pose = await self.fix()
        return pose


def _mean_pose(poses: list[Pose]) -> Pose:
    n = len(poses)
    sx = sum(math.cos(math.radians(p.theta)) for p in poses)
    sy = sum(math.sin(math.radians(p.theta)) for p in poses)
    inferred = [p for p in poses if p.inferred]
    return poses[-1].model_copy(
        update={
            "x": sum(p.x for p in poses) / n,
            "y": sum(p.y for p in poses) / n,
            "theta": normalize_angle(math.degrees(math.atan2(sy, sx))),
            "inferred": bool(inferred),
            "unknown_landmark": inferred[-1].unknown_landmark if inferred else None,
        }
    )
