"""Localization on the relative multifloor map (paper 3.2, Algorithm 1, eqs. 5-7)."""

from __future__ import annotations

import math

from maps.index import BuildingIndex, PlacedLandmark
from robot_agent.protocol import Pose
from robot_agent.stargazer import Reading


def normalize_angle(degrees: float) -> float:
    """The same angle in (-180, 180]."""
    a = math.fmod(degrees, 360.0)
    if a <= -180.0:
        a += 360.0
    elif a > 180.0:
        a -= 360.0
    return a


def pose_from_reading(placed: PlacedLandmark, reading: Reading) -> Pose:
    """Building-frame pose from one alone-mode reading under a known landmark."""
    theta_r = math.radians(placed.landmark.orientation)
    c, s = math.cos(theta_r), math.sin(theta_r)
    x_sgo = reading.x * c + reading.y * s  # eq. 5, a rotation by -theta_R
    y_sgo = -reading.x * s + reading.y * c
    theta_g = normalize_angle(reading.theta - placed.landmark.orientation)
    return Pose(
        x=x_sgo + placed.x,  # eq. 6: x_SGO + x_R + x_FR
        y=y_sgo + placed.y,  # eq. 7
        theta=theta_g,
        floor=placed.floor,
        landmark=placed.landmark.id,
    )


def reading_for_pose(placed: PlacedLandmark, x: float, y: float, theta: float) -> Reading:
    """The reading the sensor gives at building-frame pose (x, y, theta): eqs. 5-7 inverted."""
    dx, dy = x - placed.x, y - placed.y
    theta_r = math.radians(placed.landmark.orientation)
    c, s = math.cos(theta_r), math.sin(theta_r)
    return Reading(
        landmark_id=placed.landmark.id,
        theta=normalize_angle(theta + placed.landmark.orientation),
        x=dx * c - dy * s,
        y=dx * s + dy * c,
        z=placed.landmark.height,
    )


class Localizer:
    """Turns readings into poses with the map; counts what it could not use."""

    def __init__(self, index: BuildingIndex) -> None:
        self.index = index
        self.unknown_ids = 0

    def locate(self, reading: Reading, floor_hint: int | None = None) -> Pose | None:
        """Pose from a reading, or None when its landmark is not in the map (Algorithm 1).

        A cabin-landmark reading is placed at its elevator's cabin node on `floor_hint`, the
        floor the car is known to be at; without a hint (or with a floor the elevator does not
        serve) it gives None.
        """
        placed = self.index.landmark(reading.landmark_id)
        if placed is None and floor_hint is not None:
            placed = self.index.cabin_landmark(reading.landmark_id, floor_hint)
        if placed is None:
            self.unknown_ids += 1
            return None
        return pose_from_reading(placed, reading)
