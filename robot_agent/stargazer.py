"""StarGazer serial lines: parse what the sensor sends, format what the simulator sends.

Alone mode (paper 3.2): ``~^I<id>|<angle>|<x>|<y>|<z>` `` with the angle in degrees and
x, y, z in centimetres, relative to the landmark in view. The multi-ID firmware prefixes the
count: ``~^2I<id>|a|x|y|z|I<id>|a|x|y|z` ``. ``~*DeadZone` `` means no landmark in view.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

DEAD_ZONE = "~*DeadZone`"


class StarGazerSource(Protocol):
    """Where the agent's StarGazer lines come from: the RMC (`SGM`, robot_agent.rmc) or a
    serial port of the robot's PC (robot_agent.stargazer_serial)."""

    async def stargazer_line(self) -> str | None:
        """The next raw line; None when none came (taken as no landmark in view)."""
        ...


@dataclass(frozen=True, slots=True)
class Reading:
    """One landmark in view: robot pose relative to it, in metres and degrees."""

    landmark_id: int
    theta: float  # theta_SG, degrees
    x: float  # x_SG, metres
    y: float  # y_SG, metres
    z: float  # height of the landmark above the sensor, metres


class StarGazerLineError(ValueError):
    """A line that is neither a reading nor a dead-zone report."""


def parse_line(line: str) -> list[Reading]:
    """Parse one serial line into its readings; `[]` for a dead zone.

    Raises StarGazerLineError naming what is wrong for garbage lines.
    """
    text = line.strip()
    if text == DEAD_ZONE or text.startswith("~*DeadZone"):
        return []
    if not text.startswith("~^") or not text.endswith("`"):
        raise StarGazerLineError(f"not a StarGazer line: {text[:40]!r}")
    body = text[2:-1]
    count = 1
    if body[:1].isdigit():
        digits = 0
        while digits < len(body) and body[digits].isdigit():
            digits += 1
        count = int(body[:digits])
        body = body[digits:]
    fields = body.split("|")
    if count < 1 or len(fields) != 5 * count:
        raise StarGazerLineError(f"expected {count} readings of 5 fields, got {len(fields)} fields")
    readings = []
    for k in range(count):
        ident, angle, x, y, z = fields[5 * k : 5 * k + 5]
        if not ident.startswith("I") or not ident[1:].isdigit():
            raise StarGazerLineError(f"bad landmark id field {ident!r}")
        try:
            values = [float(v) for v in (angle, x, y, z)]
        except ValueError:
            raise StarGazerLineError(f"non-numeric field in {text[:60]!r}") from None
        if not all(math.isfinite(v) for v in values):
            raise StarGazerLineError(f"non-finite field in {text[:60]!r}")
        readings.append(
            Reading(int(ident[1:]), values[0], values[1] / 100, values[2] / 100, values[3] / 100)
        )
    return readings


def format_line(readings: list[Reading]) -> str:
    """The serial line the sensor would send for these readings (dead zone when empty)."""
    if not readings:
        return DEAD_ZONE
    parts = [
        f"I{r.landmark_id}|{r.theta:+.2f}|{r.x * 100:+.2f}|{r.y * 100:+.2f}|{r.z * 100:.2f}"
        for r in readings
    ]
    prefix = "" if len(readings) == 1 else str(len(readings))
    return "~^" + prefix + "|".join(parts) + "`"
