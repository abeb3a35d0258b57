"""Survey: landmark positions from measured offsets between neighbouring landmarks (3.1).

Map editors push a cart from landmark to landmark and note the offset of each pair
(`dx, dy`, floor axes). A chain of offsets gives positions by eq. 2,
`X_{n+1} = X_n + dX_n`; where the offsets close loops, the positions are the least-squares
solution of all equations `X_to - X_from = dx` (and the same for y), with one landmark per
floor fixed as the origin. Each measurement's residual is reported, and measurements that do
not fit are named and left out (one at a time, the worst first, then re-solved), so a bad
measurement is found instead of being averaged into its neighbours. A measurement that closes
no loop (a bridge) cannot be checked; its residual is always 0.

Orientations follow eq. 3: a landmark's angle in the floor frame is its installed orientation
taken against the floor's reference angle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import spsolve

from maps.model import Landmark, Measurement

MAD_TO_SIGMA = 1.4826


class SurveyError(ValueError):
    """The survey cannot be solved (e.g. the origin is not among the landmarks)."""


@dataclass(slots=True)
class SurveyResult:
    positions: dict[int, tuple[float, float]]  # landmark id -> (x, y), floor frame
    residuals: list[tuple[Measurement, float]]  # each measurement, |A p - d| in metres
    outliers: list[Measurement]  # measurements that do not fit, left out of the solution
    # Per outlier, the measurements that miss by as much: with only one loop through them
    # (a landmark fixed by two offsets) the data cannot tell which one is wrong.
    outlier_peers: list[list[Measurement]] = field(default_factory=list)
    orientations: dict[int, float] = field(default_factory=dict)  # eq. 3
    disconnected: list[int] = field(default_factory=list)  # not linked to the origin
    sigma_m: float = 0.0  # robust estimate of the measurement noise

    def landmarks(self, height: float = 2.4) -> list[Landmark]:
        """The solved landmarks as map landmarks (disconnected ones are left out)."""
        return [
            Landmark(
                id=lid,
                x=round(x, 4),
                y=round(y, 4),
                orientation=self.orientations.get(lid, 0.0),
                height=height,
            )
            for lid, (x, y) in sorted(self.positions.items())
        ]


def landmark_orientation(installed: float, reference_angle: float = 0.0) -> float:
    """Eq. 3: the landmark's angle relative to the floor reference, in (-180, 180]."""
    a = math.fmod(installed - reference_angle, 360.0)
    if a <= -180.0:
        a += 360.0
    elif a > 180.0:
        a -= 360.0
    return a


def _solve(
    n: int,
    rows: np.ndarray,
    cols_from: np.ndarray,
    cols_to: np.ndarray,
    d: np.ndarray,
    origin: int,
    origin_xy: tuple[float, float],
) -> np.ndarray:
    """Least-squares positions (n x 2) with `origin` fixed; normal equations A^T A p = A^T d."""
    m = len(rows)
    data = np.concatenate([-np.ones(m), np.ones(m)])
    a = coo_matrix(
        (data, (np.concatenate([rows, rows]), np.concatenate([cols_from, cols_to]))), shape=(m, n)
    ).tocsr()
    free = np.ones(n, dtype=bool)
    free[origin] = False
    a_free = a[:, free]
    # Move the fixed origin to the right-hand side.
    rhs = d - a[:, [origin]].toarray() @ np.asarray(origin_xy, dtype=float)[None, :]
    normal = (a_free.T @ a_free).tocsc()
    solution = spsolve(normal, a_free.T @ rhs)
    p = np.empty((n, 2))
    p[origin] = origin_xy
    p[free] = np.asarray(solution).reshape(-1, 2)
    return p


def solve_survey(
    floor_landmarks_orientation: dict[int, float],
    measurements: list[Measurement],
    origin_id: int,
    origin_xy: tuple[float, float] = (0.0, 0.0),
    *,
    reference_angle: float = 0.0,
    outlier_sigmas: float = 4.0,
    min_outlier_m: float = 0.05,
) -> SurveyResult:
    """Positions of one floor's landmarks from measured offsets (eq. 2, least squares on loops).

    `floor_landmarks_orientation` maps each landmark ID to its installed orientation;
    landmarks that appear only in `measurements` get orientation 0. A measurement is an
    outlier when its residual exceeds both `outlier_sigmas` robust noise estimates and
    `min_outlier_m`; outliers are removed worst first and the rest re-solved.
    Raises SurveyError when `origin_id` is neither a landmark nor in a measurement.
    """
    ids = sorted(
        set(floor_landmarks_orientation)
        | {m.from_id for m in measurements}
        | {m.to_id for m in measurements}
    )
    if origin_id not in ids:
        raise SurveyError(f"origin landmark {origin_id} is not among the surveyed landmarks")
    column = {lid: k for k, lid in enumerate(ids)}
    n = len(ids)
    orientations = {
        lid: landmark_orientation(floor_landmarks_orientation.get(lid, 0.0), reference_angle)
        for lid in ids
    }
    usable = [m for m in measurements if m.from_id != m.to_id]
    cf = np.array([column[m.from_id] for m in usable], dtype=np.int64)
    ct = np.array([column[m.to_id] for m in usable], dtype=np.int64)
    d = np.array([(m.dx, m.dy) for m in usable], dtype=float).reshape(-1, 2)

    graph = coo_matrix((np.ones(len(usable)), (cf, ct)), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    linked = labels == labels[column[origin_id]]
    disconnected = [lid for lid in ids if not linked[column[lid]]]
    # Renumber the origin's component.
    keep_cols = np.flatnonzero(linked)
    sub = np.full(n, -1, dtype=np.int64)
    sub[keep_cols] = np.arange(len(keep_cols))
    in_component = linked[cf] if len(usable) else np.zeros(0, dtype=bool)
    meas_idx = np.flatnonzero(in_component)
    active = np.ones(len(meas_idx), dtype=bool)
    origin = int(sub[column[origin_id]])

    outliers: list[int] = []
    peers: list[list[int]] = []
    sigma = 0.0
    while True:
        idx = meas_idx[active]
        p = _solve(
            len(keep_cols),
            np.arange(len(idx)),
            sub[cf[idx]],
            sub[ct[idx]],
            d[idx],
            origin,
            origin_xy,
        )
        r = p[sub[ct[meas_idx]]] - p[sub[cf[meas_idx]]] - d[meas_idx]
        magnitude = np.hypot(r[:, 0], r[:, 1])
        components = r[active].ravel()
        sigma = float(MAD_TO_SIGMA * np.median(np.abs(components))) if components.size else 0.0
        limit = max(outlier_sigmas * sigma, min_outlier_m)
        candidates = np.where(active, magnitude, -1.0)
        worst = int(np.argmax(candidates)) if candidates.size else -1
        if worst < 0 or candidates[worst] <= limit:
            break
        # Measurements missing by the same amount (to rounding) are indistinguishable: leave
        # out the first (a rule that does not depend on floating-point noise) and name the
        # others beside it.
        tolerance = max(1e-9, 1e-6 * float(candidates[worst]))
        tied = np.flatnonzero(active & (magnitude >= candidates[worst] - tolerance))
        worst = int(tied[0])
        # Leaving out a bridge would cut landmarks off; a bridge's residual is 0 anyway.
        active[worst] = False
        outliers.append(worst)
        peers.append([int(k) for k in tied[1:]])

    positions = {
        ids[col]: (float(p[sub[col], 0]), float(p[sub[col], 1])) for col in keep_cols.tolist()
    }
    residual_of = {int(meas_idx[k]): float(magnitude[k]) for k in range(len(meas_idx))}
    residuals = [(m, residual_of.get(k, 0.0)) for k, m in enumerate(usable)]
    return SurveyResult(
        positions=positions,
        residuals=residuals,
        outliers=[usable[int(meas_idx[k])] for k in outliers],
        outlier_peers=[[usable[int(meas_idx[k])] for k in group] for group in peers],
        orientations={lid: orientations[lid] for lid in positions},
        disconnected=disconnected,
        sigma_m=sigma,
    )
