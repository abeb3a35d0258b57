"""Driving along planned points with StarGazer fixes (paper 3.2-3.3).

The robot's onboard computer only drives straight and turns; the agent closes the loop:
fix the pose from ceiling landmarks, turn towards the next point, drive at most one step,
fix again. Between fixes the pose is dead-reckoned from the commanded motion; a pose with
no landmark in view is reported as inferred.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Awaitable, Callable
from dataclasses import dataclass

from robot_agent.localization import Localizer, normalize_angle
from robot_agent.protocol import Pose
from robot_agent.rmc import RmcClient, RmcError
from robot_agent.settings import AgentSettings
from robot_agent.stargazer import StarGazerLineError, parse_line

log = logging.getLogger("labfleet.navigation")


class Stopped(Exception):
    """Raised between steps when the job must stop (cancel or problem elsewhere)."""


class NavigationError(Exception):
    """The robot could not reach a point (blocked, lost, or out of attempts)."""


@dataclass
class SensorStats:
    """What the localization could not use; reported with the robot's state."""

    dead_zones: int = 0
    garbage_lines: int = 0
    unknown_ids: int = 0


class Navigator:
    """Closed-loop driving of one robot; owns the robot's pose estimate."""

    def __init__(
        self,
        rmc: RmcClient,
        localizer: Localizer,
        settings: AgentSettings,
        pose: Pose | None = None,
    ) -> None:
        self.rmc = rmc
        self.localizer = localizer
        self.settings = settings
        self.pose = pose
        self.stats = SensorStats()
        self.floor_hint: int | None = pose.floor if pose else None
        # StarGazer ID of the landmark overhead at the last fix, known to the map or not
        # (a cabin landmark says which car the robot stands in); None under no landmark.
        self.landmark_id: int | None = None
        self.should_stop: Callable[[], bool] = lambda: False
        # Opens the automatic door with this id (paper 4: doors on the robot's path).
        self.open_door: Callable[[str], Awaitable[bool]] | None = None

    def check_stop(self) -> None:
        """Raise Stopped when the job must stop."""
        if self.should_stop():
            raise Stopped()

    async def fix(self, readings: int = 1) -> Pose:
        """Fix the pose from up to `readings` StarGazer lines (averaged); dead-reckon otherwise."""
        poses: list[Pose] = []
        for _ in range(readings * 3):
            if len(poses) >= readings:
                break
            line = await self.rmc.stargazer_line()
            try:
                parsed = parse_line(line)
            except StarGazerLineError:
                self.stats.garbage_lines += 1
                continue
            if not parsed:
                self.stats.dead_zones += 1
                self.landmark_id = None
                break  # nothing overhead: asking again at the same spot will not help
            self.landmark_id = parsed[0].landmark_id
            pose = self.localizer.locate(parsed[0], floor_hint=self.floor_hint)
            if pose is None:
                self.stats.unknown_ids += 1
                continue
            poses.append(pose)
        if poses:
            self.pose = _mean_pose(poses)
            self.floor_hint = self.pose.floor
        elif self.pose is not None:
            self.pose = self.pose.model_copy(update={"inferred": True})
        else:
            raise NavigationError("no landmark in view and no previous pose: the robot is lost")
        return self.pose

    async def rotate(self, degrees: float) -> None:
        turned = await self.rmc.rotate(degrees)
        if self.pose is not None:
            theta = normalize_angle(self.pose.theta + turned)
            self.pose = self.pose.model_copy(update={"theta": theta})

    async def move(self, metres: float) -> None:
        try:
            moved = await self.rmc.move(metres, self.settings.drive_speed)
        except RmcError as exc:
            if exc.code != "blocked":
                raise NavigationError(f"{exc.code}: {exc.message}") from None
            moved = await self._blocked(exc.message)
        if self.pose is not None:
            t = math.radians(self.pose.theta)
            self.pose = self.pose.model_copy(
                update={
                    "x": self.pose.x + moved * math.cos(t),
                    "y": self.pose.y + moved * math.sin(t),
                }
            )

    async def _blocked(self, message: str) -> float:
        """A closed door stopped the move: open it and carry on; returns the metres moved."""
        words = message.split()
        moved = float(words[0]) if words and _is_number(words[0]) else 0.0
        door = words[-1] if len(words) >= 3 and words[-2] == "door" else None
        log.info("blocked after %.2f m by %s", moved, door or message)
        if door is None or self.open_door is None or not await self.open_door(door):
            raise NavigationError(f"blocked: {message}")
        return moved

    async def drive_to(self, x: float, y: float, tolerance: float, readings: int = 1) -> Pose:
        """Drive until the fixed pose is within `tolerance` metres of (x, y)."""
        for _ in range(60):
            self.check_stop()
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

    async def turn_to(self, heading: float) -> None:
        pose = await self.fix()
        turn = normalize_angle(heading - pose.theta)
        if abs(turn) > self.settings.heading_tolerance_deg:
            await self.rotate(turn)

    async def follow(self, points: list[tuple[float, float]], final_tolerance: float) -> Pose:
        """Drive through `points` in order; the last one with `final_tolerance`."""
        pose = self.pose
        for k, (x, y) in enumerate(points):
            last = k == len(points) - 1
            tol = final_tolerance if last else self.settings.waypoint_tolerance_m
            readings = self.settings.readings_per_fix if last else 1
            pose = await self.drive_to(x, y, tol, readings)
        if pose is None:
            pose = await self.fix()
        return pose


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _mean_pose(poses: list[Pose]) -> Pose:
    n = len(poses)
    sx = sum(math.cos(math.radians(p.theta)) for p in poses)
    sy = sum(math.sin(math.radians(p.theta)) for p in poses)
    return poses[-1].model_copy(
        update={
            "x": sum(p.x for p in poses) / n,
            "y": sum(p.y for p in poses) / n,
            "theta": normalize_angle(math.degrees(math.atan2(sy, sx))),
            "inferred": False,
        }
    )
