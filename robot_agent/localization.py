"""Localization on the relative multifloor map (paper 3.2, Algorithm 1, eqs. 5-7).

`Localizer.locate` turns one reading into a building-frame pose; `Localizer.update` takes raw
serial lines as they come, never raises, counts dead zones, garbage lines and unknown IDs,
and infers a misread landmark from the last landmark seen and the next one on the planned
path (paper 3.2), marking such poses `inferred`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from maps.frames import floor_offset
from maps.index import BuildingIndex, PlacedLandmark
from robot_agent.protocol import Pose
from robot_agent.stargazer import Reading, StarGazerLineError, parse_line

# ok: located from a landmark in the map; inferred: from a misread landmark, inferred;
# dead_zone: no landmark in view (last pose kept, inferred); garbage: not a StarGazer line;
# unknown: a landmark not in the map and nothing to infer it from.
LocalizationStatus = Literal["ok", "inferred", "dead_zone", "garbage", "unknown"]


@dataclass(frozen=True, slots=True)
class LocalizationResult:
    """What one serial line told: a pose (or None) and why."""

    status: LocalizationStatus
    pose: Pose | None
    readings: list[Reading] = field(default_factory=list)
    detail: str = ""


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
    x_sgo, y_sgo = floor_offset(reading.x, reading.y, placed.landmark.orientation)  # eq. 5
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
        self.dead_zones = 0
        self.garbage_lines = 0
        self.inferred = 0
        self.last_pose: Pose | None = None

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

    def _placed(self, landmark_id: int, floor_hint: int | None) -> PlacedLandmark | None:
        placed = self.index.landmark(landmark_id)
        if placed is None:
            if floor_hint is None and self.last_pose is not None:
                floor_hint = self.last_pose.floor
            if floor_hint is not None:
                placed = self.index.cabin_landmark(landmark_id, floor_hint)
        return placed

    def update(
        self,
        line: str | None,
        floor_hint: int | None = None,
        planned_next_landmark: int | None = None,
        expected: Pose | None = None,
        gate_m: float = 0.6,
    ) -> LocalizationResult:
        """Localize from one raw serial line; never raises.

        - several landmarks in view (multi-ID line): the one nearest the robot (smallest
          x^2 + y^2 in the sensor frame, the most accurate reading) among those the map knows;
        - a cabin landmark is placed on `floor_hint` (else on the last known floor);
        - `~*DeadZone`` or a missing line (None or empty): counted; the last pose is returned,
          marked inferred;
        - a line that is not StarGazer output: counted, pose None;
        - only unknown IDs: resolved as the landmark coming into view (`planned_next_landmark`)
          or the last landmark seen (3.2). With `expected` (the pose dead-reckoned from the
          last fix) a candidate counts only when the pose it gives lies within `gate_m` of it,
          so a landmark that is missing from the map is not taken for its neighbour; status
          "unknown" when none fits. The pose is marked inferred.
        """
        if not line or not line.strip():
            readings: list[Reading] = []
        else:
            try:
                readings = parse_line(line)
            except StarGazerLineError as exc:
                self.garbage_lines += 1
                return LocalizationResult("garbage", None, [], str(exc))
        if not readings:
            self.dead_zones += 1
            last = self.last_pose
            pose = None if last is None else last.model_copy(update={"inferred": True})
            return LocalizationResult("dead_zone", pose, [], "no landmark in view")
        known = []
        for reading in readings:
            placed = self._placed(reading.landmark_id, floor_hint)
            if placed is None:
                self.unknown_ids += 1
            else:
                known.append((reading.x * reading.x + reading.y * reading.y, placed, reading))
        if known:
            _, placed, reading = min(known, key=lambda item: item[0])
            pose = pose_from_reading(placed, reading)
            self.last_pose = pose
            return LocalizationResult("ok", pose, readings)
        return self._infer(readings, floor_hint, planned_next_landmark, expected, gate_m)

    def _infer(
        self,
        readings: list[Reading],
        floor_hint: int | None,
        planned_next: int | None,
        expected: Pose | None = None,
        gate_m: float = 0.6,
    ) -> LocalizationResult:
        """3.2: a landmark not recognised is the next planned one or the last one seen."""
        last = self.last_pose
        candidates = []
        for landmark_id in (planned_next, None if last is None else last.landmark):
            if landmark_id is None:
                continue
            placed = self._placed(landmark_id, floor_hint)
            if placed is not None and placed not in candidates:
                candidates.append(placed)
        reading = min(readings, key=lambda r: r.x * r.x + r.y * r.y)
        ids = ", ".join(str(r.landmark_id) for r in readings)
        poses = [pose_from_reading(placed, reading) for placed in candidates]
        if expected is not None:
            # Only a candidate that agrees with where the robot must be (dead reckoning).
            fits = [
                (math.hypot(p.x - expected.x, p.y - expected.y), k) for k, p in enumerate(poses)
            ]
            fits = [(d, k) for d, k in fits if d <= gate_m and poses[k].floor == expected.floor]
            poses = [poses[min(fits)[1]]] if fits else []
        if not poses:
            return LocalizationResult("unknown", None, readings, f"landmark {ids} not in the map")
        # The last landmark was read correctly, so an ID that is not in the map is most
        # likely the next planned landmark coming into view; without a plan, the last one.
        pose = poses[0].model_copy(update={"inferred": True})
        self.inferred += 1
        self.last_pose = pose
        return LocalizationResult(
            "inferred", pose, readings, f"landmark {reading.landmark_id} read as {pose.landmark}"
        )
