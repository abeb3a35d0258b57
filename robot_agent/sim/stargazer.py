"""The simulated StarGazer: which ceiling landmark is in view and the serial line it sends.

Paper 3.1-3.2: in alone mode the sensor reports its pose relative to the landmark in view;
between landmarks that are far apart it reports a dead zone. A landmark is in view when its
horizontal distance is within `view_radius`; the nearest wins (the multi-ID firmware
reports the two nearest). Readings are made with `reading_for_pose`, the exact inverse of
eqs. 5-7, plus noise, so the agent's localization recovers the true pose within the noise.
Inside a cabin only the cabin landmark is seen; closer than 1.1 m the sensor cannot read it
correctly (3.1), so it reports a dead zone or a wrong reading.
"""

from __future__ import annotations

import dataclasses
import math
import random

from maps.index import BuildingIndex, PlacedLandmark
from robot_agent.localization import normalize_angle, reading_for_pose
from robot_agent.sim.settings import SimSettings
from robot_agent.stargazer import DEAD_ZONE, Reading, format_line


class StarGazerModel:
    """Landmarks in view and serial lines for poses; one per world, shared by all robots."""

    def __init__(self, index: BuildingIndex, settings: SimSettings) -> None:
        self.settings = settings
        self._cell = settings.view_radius
        self._grid: dict[tuple[int, int, int], list[PlacedLandmark]] = {}
        for placed in index.landmarks.values():
            key = (placed.floor, *self._cell_of(placed.x, placed.y))
            self._grid.setdefault(key, []).append(placed)

    def _cell_of(self, x: float, y: float) -> tuple[int, int]:
        return math.floor(x / self._cell), math.floor(y / self._cell)

    def in_view(self, floor: int, x: float, y: float) -> list[PlacedLandmark]:
        """Floor landmarks within the view radius of (x, y), nearest first."""
        i, j = self._cell_of(x, y)
        radius = self.settings.view_radius
        found = []
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                for placed in self._grid.get((floor, i + di, j + dj), ()):
                    d = math.hypot(placed.x - x, placed.y - y)
                    if d <= radius:
                        found.append((d, placed.landmark.id, placed))
        found.sort(key=lambda item: (item[0], item[1]))
        return [placed for _, _, placed in found]

    def line(
        self,
        floor: int,
        x: float,
        y: float,
        theta: float,
        rng: random.Random,
        cabin: PlacedLandmark | None = None,
    ) -> str:
        """The serial line the sensor sends at this true pose (noise and failures from `rng`).

        `cabin` is the cabin landmark when the robot is inside a car; then it is the only one.
        """
        s = self.settings
        if rng.random() < s.garbage_rate:
            return _garbage(rng)
        if cabin is not None:
            clearance = cabin.landmark.height - s.sensor_height
            if clearance < s.min_clearance:
                # 3.1: too close to read correctly; dead zone or a wrong position.
                if rng.random() < 0.5:
                    return DEAD_ZONE
                wrong = reading_for_pose(
                    cabin,
                    x + rng.uniform(-0.6, 0.6),
                    y + rng.uniform(-0.6, 0.6),
                    rng.uniform(-180, 180),
                )
                return format_line([dataclasses.replace(wrong, z=clearance)])
            visible = [cabin] if math.hypot(cabin.x - x, cabin.y - y) <= s.view_radius else []
        else:
            visible = self.in_view(floor, x, y)
        if not visible:
            return DEAD_ZONE
        visible = visible[: 2 if s.multi_id else 1]
        if s.multi_id_far_first:
            visible.reverse()
        readings = [self._reading(placed, x, y, theta, rng) for placed in visible]
        if rng.random() < s.misread_rate:
            first = readings[0]
            flipped = first.landmark_id ^ (1 << rng.randrange(12))  # one bad bit in the ID
            readings[0] = dataclasses.replace(first, landmark_id=flipped)
        return format_line(readings)

    def _reading(
        self, placed: PlacedLandmark, x: float, y: float, theta: float, rng: random.Random
    ) -> Reading:
        s = self.settings
        exact = reading_for_pose(placed, x, y, theta)
        return Reading(
            landmark_id=exact.landmark_id,
            theta=normalize_angle(exact.theta + rng.gauss(0.0, s.theta_sigma)),
            x=exact.x + rng.gauss(0.0, s.xy_sigma),
            y=exact.y + rng.gauss(0.0, s.xy_sigma),
            z=placed.landmark.height - s.sensor_height,
        )


def _garbage(rng: random.Random) -> str:
    """A line as a sensor sends on a bad serial link: truncated, garbled or not numeric."""
    kind = rng.randrange(4)
    if kind == 0:
        return "~^I" + str(rng.randrange(10000)) + "|+1"  # truncated
    if kind == 1:
        return "~^I" + str(rng.randrange(10000)) + "|+1x.20|-4.1|3.5|240.00`"
    if kind == 2:
        return "".join(rng.choice("~^I|+-.0123456789`") for _ in range(rng.randrange(3, 30)))
    return "~^3I12|+1.00|+2.00|-3.00|240.00`"  # count does not match the fields
