"""Plane geometry for the simulated floor: walls a robot cannot drive through, sonar rays."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Wall:
    """A straight wall segment (a door leaf, a cabin back wall) on one floor, building frame.

    `cx, cy` is its centre, `nx, ny` the unit normal, `half_width` half its length.
    """

    cx: float
    cy: float
    nx: float
    ny: float
    half_width: float

    def signed_distance(self, x: float, y: float) -> float:
        """Distance from the wall's line along its normal (sign tells the side)."""
        return (x - self.cx) * self.nx + (y - self.cy) * self.ny

    def lateral(self, x: float, y: float) -> float:
        """Offset along the wall from its centre."""
        return -(x - self.cx) * self.ny + (y - self.cy) * self.nx


def wall_across(x: float, y: float, direction_deg: float, half_width: float) -> Wall:
    """A wall centred at (x, y) across travel in `direction_deg` (its normal points that way)."""
    a = math.radians(direction_deg)
    return Wall(x, y, math.cos(a), math.sin(a), half_width)


def first_contact(
    x0: float, y0: float, x1: float, y1: float, walls: list[Wall], radius: float
) -> tuple[float, Wall | None]:
    """How far (0..1) along the step p0 -> p1 a disc of `radius` gets before touching a wall.

    A robot already overlapping a wall may move (so it can back away from a door that
    closed on it); it is only stopped when it would come closer from outside.
    """
    best, hit = 1.0, None
    for wall in walls:
        d0 = wall.signed_distance(x0, y0)
        d1 = wall.signed_distance(x1, y1)
        if abs(d0) < radius:
            continue
        side = 1.0 if d0 > 0 else -1.0
        if side * d1 >= radius:
            continue
        frac = (abs(d0) - radius) / (abs(d0) - side * d1)
        xs, ys = x0 + frac * (x1 - x0), y0 + frac * (y1 - y0)
        if abs(wall.lateral(xs, ys)) > wall.half_width + radius:
            continue
        if frac < best:
            best, hit = frac, wall
    return max(0.0, best), hit


def ray_distance(
    x: float, y: float, heading_deg: float, walls: list[Wall], max_range: float
) -> float:
    """Distance from (x, y) along `heading_deg` to the nearest wall, at most `max_range`."""
    a = math.radians(heading_deg)
    dx, dy = math.cos(a), math.sin(a)
    best = max_range
    for wall in walls:
        denom = dx * wall.nx + dy * wall.ny
        if abs(denom) < 1e-9:
            continue
        t = -wall.signed_distance(x, y) / denom
        if t < 0 or t >= best:
            continue
        if abs(wall.lateral(x + t * dx, y + t * dy)) <= wall.half_width:
            best = t
    return best


def to_arm_frame(
    robot_x: float, robot_y: float, robot_theta: float, x: float, y: float
) -> tuple[float, float]:
    """A world point in the robot's arm frame (origin at the robot centre, x forward, y left)."""
    a = math.radians(robot_theta)
    dx, dy = x - robot_x, y - robot_y
    return dx * math.cos(a) + dy * math.sin(a), -dx * math.sin(a) + dy * math.cos(a)


def from_arm_frame(
    robot_x: float, robot_y: float, robot_theta: float, ax: float, ay: float
) -> tuple[float, float]:
    """An arm-frame point (x forward, y left) in the world frame."""
    a = math.radians(robot_theta)
    return (
        robot_x + ax * math.cos(a) - ay * math.sin(a),
        robot_y + ax * math.sin(a) + ay * math.cos(a),
    )
