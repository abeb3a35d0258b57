"""Camera-arm calibration as a procedure (paper 3.4.1 (h)): recorded pairs -> the transform.

The arm's tool tip is touched to markers the depth camera sees; each touch gives one pair
(camera XYZ, arm XYZ) in metres. The rigid transform minimising the squared distances is the
Kabsch fit (`robot_agent.vision.geometry.calibrate_camera_to_arm`). This module reads the
pairs, refuses a fit that cannot be trusted (fewer than `MIN_PAIRS` pairs, pairs on one
line, an RMS residual over the threshold), reports each pair's residual, and writes the
transform into the robot's settings file as `LABFLEET_VISION_CAMERA_TO_ARM`, the variable
the vision settings read.
"""

from __future__ import annotations

import csv
import json
import math
import pathlib
from dataclasses import dataclass

import numpy as np

COLUMNS = ("cam_x", "cam_y", "cam_z", "arm_x", "arm_y", "arm_z")
MIN_PAIRS = 4
MIN_SPREAD_M = 0.01  # pairs whose camera points lie within this of one line are collinear
DEFAULT_MAX_RMS_M = 0.003
SETTINGS_KEY = "LABFLEET_VISION_CAMERA_TO_ARM"


class CalibrationError(ValueError):
    """The pairs cannot give a trustworthy transform; the message says why."""


@dataclass(frozen=True)
class CameraArmFit:
    """The fitted 4x4 camera->arm transform with each pair's residual (metres)."""

    transform: np.ndarray
    residuals: list[float]

    @property
    def rms_m(self) -> float:
        return math.sqrt(sum(r * r for r in self.residuals) / len(self.residuals))

    @property
    def rotation_deg(self) -> float:
        """The rotation's angle (axis-angle), degrees."""
        cos = (np.trace(self.transform[:3, :3]) - 1.0) / 2.0
        return math.degrees(math.acos(max(-1.0, min(1.0, float(cos)))))


def read_pairs(path: str | pathlib.Path) -> tuple[np.ndarray, np.ndarray]:
    """(camera points, arm points), each (N, 3), from a CSV with the `COLUMNS` header.

    Raises CalibrationError naming a missing column or a bad cell (row numbers are the
    file's, the header being row 1).
    """
    with open(path, newline="") as handle:
        reader = csv.DictReader(handle)
        header = [name.strip().lower() for name in reader.fieldnames or []]
        missing = [c for c in COLUMNS if c not in header]
        if missing:
            raise CalibrationError(f"{path}: missing column(s) {', '.join(missing)}")
        rows = []
        for number, raw in enumerate(reader, start=2):
            row = {k.strip().lower(): v for k, v in raw.items() if k is not None}
            if all(not (row.get(c) or "").strip() for c in COLUMNS):
                continue
            try:
                values = [float(row[c]) for c in COLUMNS]
            except (TypeError, ValueError):
                raise CalibrationError(f"{path}: row {number}: expected six numbers") from None
            if not all(math.isfinite(v) for v in values):
                raise CalibrationError(f"{path}: row {number}: not a finite number")
            rows.append(values)
    table = np.asarray(rows, dtype=float).reshape(-1, 6)
    return table[:, :3], table[:, 3:]


def fit_camera_to_arm(
    camera: np.ndarray, arm: np.ndarray, max_rms_m: float = DEFAULT_MAX_RMS_M
) -> CameraArmFit:
    """The camera->arm transform of the pairs, or CalibrationError when it is not trustworthy.

    Refused: fewer than `MIN_PAIRS` pairs; camera points within `MIN_SPREAD_M` (RMS) of one
    line (the rotation about that line is then not determined); an RMS residual above
    `max_rms_m` (a pair recorded wrongly, or the camera moved while recording).
    """
    from robot_agent.vision.geometry import calibrate_camera_to_arm, camera_to_arm

    n = len(camera)
    if n < MIN_PAIRS:
        raise CalibrationError(
            f"{n} pair(s): a camera-arm calibration needs at least {MIN_PAIRS} pairs "
            "not on one line"
        )
    centred = camera - camera.mean(axis=0)
    singular = np.linalg.svd(centred, compute_uv=False)
    off_line = math.sqrt(float(singular[1] ** 2 + singular[2] ** 2) / n)
    if off_line < MIN_SPREAD_M:
        raise CalibrationError(
            f"the {n} camera points are collinear (within {off_line * 1000:.1f} mm of one "
            f"line): record pairs spread in two directions at least"
        )
    transform = calibrate_camera_to_arm(camera, arm)
    moved = camera_to_arm(camera, transform)
    residuals = [float(d) for d in np.linalg.norm(moved - arm, axis=1)]
    fit = CameraArmFit(transform, residuals)
    if fit.rms_m > max_rms_m:
        worst = int(np.argmax(residuals))
        raise CalibrationError(
            f"RMS residual {fit.rms_m * 1000:.1f} mm is above {max_rms_m * 1000:.1f} mm "
            f"(worst: pair {worst + 1}, {residuals[worst] * 1000:.1f} mm); check that pair "
            "and record again"
        )
    return fit


def write_settings(path: str | pathlib.Path, transform: np.ndarray) -> None:
    """Set `LABFLEET_VISION_CAMERA_TO_ARM` in the robot's settings file (an env file: one
    `NAME=value` a line), keeping its other lines; the file is created if missing."""
    path = pathlib.Path(path)
    rows = [[round(float(v), 6) for v in row] for row in transform]
    rows[3] = [0.0, 0.0, 0.0, 1.0]
    line = f"{SETTINGS_KEY}={json.dumps(rows)}"
    kept = []
    if path.exists():
        kept = [
            old
            for old in path.read_text().splitlines()
            if not old.strip().startswith(f"{SETTINGS_KEY}=")
        ]
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("\n".join([*kept, line]) + "\n")
    tmp.replace(path)
