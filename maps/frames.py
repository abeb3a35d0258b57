"""A landmark's axes and floor axes (paper 3.2, eq. 5), without heavy imports.

The sheet reader runs in a worker with a memory limit and the agent on a robot: both need
this rotation, neither the survey solver's numpy and scipy.
"""

from __future__ import annotations

import math


def floor_offset(dx_raw: float, dy_raw: float, installed: float) -> tuple[float, float]:
    """A StarGazer reading in a landmark's axes turned into floor axes (eq. 5).

    `installed` is the landmark's installed orientation theta_R, degrees: the rotation by
    -theta_R, `dX = dx cos(theta_R) + dy sin(theta_R)`, `dY = -dx sin(theta_R) + dy cos(theta_R)`
    (for 90: dX = dy, dY = -dx, the paper's table).
    """
    t = math.radians(installed)
    c, s = math.cos(t), math.sin(t)
    return dx_raw * c + dy_raw * s, -dx_raw * s + dy_raw * c
