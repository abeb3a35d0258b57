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

This module is the one survey solver: the CLI (`labfleet map survey`), the API
(`POST /map/survey`, `POST /map/sheet`, map validation on every save) and the web editor (which
calls the API as the map editor types) all solve and flag through `survey_floor`, with one
origin rule (`survey_origin`) and one way of naming rows (`SolvedFloor.flags`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import spsolve

from maps.model import Floor, Landmark, Measurement

MAD_TO_SIGMA = 1.4826
# A measurement missing the solved positions by more than this is flagged; it is also the
# least residual that makes an outlier (`solve_survey`'s `min_outlier_m`).
RESIDUAL_LIMIT_M = 0.05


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
    min_outlier_m: float = RESIDUAL_LIMIT_M,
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


# ------------------------------------------------------------ one floor, as editors see it


def survey_origin(origin_landmark: int | None, measurements: Sequence[Measurement]) -> int:
    """The origin rule everywhere: the floor's origin landmark when a measurement names it,
    else the first measurement's `from` landmark. Raises SurveyError without measurements."""
    if not measurements:
        raise SurveyError("no measurements to solve")
    measured = {m.from_id for m in measurements} | {m.to_id for m in measurements}
    if origin_landmark is not None and origin_landmark in measured:
        return origin_landmark
    return measurements[0].from_id


FlagKind = Literal["outlier", "suspect", "residual"]


@dataclass(frozen=True, slots=True)
class SurveyFlag:
    """Why one measurement is flagged; `message` names the rows to check."""

    index: int  # position in `SolvedFloor.measurements`
    kind: FlagKind  # outlier: left out; suspect: as likely the wrong one; residual: misses
    message: str


def _rows_text(rows: Sequence[int]) -> str:
    named = [f"row {r}" for r in rows]
    return named[0] if len(named) == 1 else ", ".join(named[:-1]) + " or " + named[-1]


def _shared_landmark(group: Sequence[Measurement]) -> int | None:
    """The landmark every measurement of `group` ends at (a corner fixed by these only)."""
    common = set.intersection(*({m.from_id, m.to_id} for m in group))
    return min(common) if len(common) == 1 else None


@dataclass(frozen=True, slots=True)
class SolvedFloor:
    """One floor's survey: the measurements solved, their row numbers, the origin used and
    the solution. `rows[k]` numbers `measurements[k]` as the map editor sees it: the row of
    the editor's table, or of the sheet (both count the first measurement as row 1).
    `orientations` are installed orientations given with the measurements (a sheet column).
    """

    measurements: list[Measurement]
    rows: list[int]
    origin_id: int
    result: SurveyResult
    orientations: dict[int, float]
    residual_limit_m: float = RESIDUAL_LIMIT_M

    def _groups(self) -> list[list[int]]:
        """Per outlier, its index and those of the measurements it cannot be told from."""
        index = {id(m): k for k, m in enumerate(self.measurements)}
        return [
            [index[id(m)], *(index[id(p)] for p in peers)]
            for m, peers in zip(self.result.outliers, self.result.outlier_peers, strict=True)
        ]

    def flags(self) -> list[SurveyFlag]:
        """Each flagged measurement, in row order; both rows of an undecidable pair (one
        loop through a landmark fixed by two offsets) carry the same message."""
        residual = {id(m): r for m, r in self.result.residuals}
        out: list[SurveyFlag] = []
        grouped: set[int] = set()
        for group in self._groups():
            grouped |= set(group)
            first = self.measurements[group[0]]
            r = residual[id(first)]
            if len(group) == 1:
                message = (
                    f"{_rows_text([self.rows[group[0]]])} ({first.from_id} -> {first.to_id}) "
                    f"does not fit the others (residual {r:.3f} m); check it, or remove it"
                )
                out.append(SurveyFlag(group[0], "outlier", message))
                continue
            members = [self.measurements[k] for k in group]
            corner = _shared_landmark(members)
            why = (
                f"landmark {corner} is fixed by these {len(group)} offsets only (one loop)"
                if corner is not None
                else "only one loop runs through them"
            )
            pairs = " or ".join(f"{m.from_id} -> {m.to_id}" for m in members)
            message = (
                f"{_rows_text(sorted(self.rows[k] for k in group))} ({pairs}) does not fit the "
                f"others (residual {r:.3f} m); {why}, so the survey cannot tell which is wrong: "
                "check each"
            )
            out += [
                SurveyFlag(k, "outlier" if k == group[0] else "suspect", message) for k in group
            ]
        index = {id(m): k for k, m in enumerate(self.measurements)}
        for m, r in self.result.residuals:
            k = index[id(m)]
            if k not in grouped and r > self.residual_limit_m:
                message = (
                    f"{_rows_text([self.rows[k]])} ({m.from_id} -> {m.to_id}) misses the solved "
                    f"positions by {r:.3f} m, more than {self.residual_limit_m:g} m"
                )
                out.append(SurveyFlag(k, "residual", message))
        return sorted(out, key=lambda f: f.index)

    def unfit(self) -> list[tuple[int, str]]:
        """(measurement index, message) once per problem: each outlier (with the rows it
        cannot be told from), each residual over the limit, each landmark cut off the origin."""
        issues: list[tuple[int, str]] = []
        seen: set[str] = set()
        for flag in self.flags():
            if flag.message not in seen:
                seen.add(flag.message)
                issues.append((flag.index, flag.message))
        for landmark_id in self.result.disconnected:
            first = next(
                (k for k, m in enumerate(self.measurements) if landmark_id in (m.from_id, m.to_id)),
                0,
            )
            issues.append(
                (
                    first,
                    f"landmark {landmark_id} is not linked to the origin {self.origin_id} "
                    "by any chain of measurements",
                )
            )
        return sorted(issues)


def survey_floor(
    floor: Floor | None,
    measurements: Sequence[Measurement],
    origin_id: int | None = None,
    orientations: dict[int, float] | None = None,
    rows: Sequence[int] | None = None,
) -> SolvedFloor:
    """Solve one floor's offsets (eq. 2, least squares on loops); raises SurveyError.

    The origin is `origin_id` (which must be measured), else `survey_origin` of the floor's
    origin landmark; it keeps its position on `floor` (the start point when it is new).
    Orientations come from `orientations` (a sheet), else `floor`'s landmarks, else 0.
    `rows` numbers the measurements (default 1, 2, ...).
    """
    if not measurements:
        raise SurveyError("no measurements to solve")
    landmarks = {lm.id: lm for lm in floor.landmarks} if floor is not None else {}
    measured = [m.from_id for m in measurements] + [m.to_id for m in measurements]
    if origin_id is None:
        origin_id = survey_origin(floor.origin_landmark if floor else None, measurements)
    elif origin_id not in measured:
        raise SurveyError(f"origin landmark {origin_id} is in none of the measurements")
    row_numbers = list(rows) if rows is not None else list(range(1, len(measurements) + 1))
    if len(row_numbers) != len(measurements):
        raise SurveyError(f"{len(row_numbers)} row numbers for {len(measurements)} measurements")
    given = orientations or {}
    installed = {
        lid: given.get(lid, landmarks[lid].orientation if lid in landmarks else 0.0)
        for lid in set(measured)
    }
    origin = landmarks.get(origin_id)
    origin_xy = (origin.x, origin.y) if origin is not None else (0.0, 0.0)
    result = solve_survey(installed, list(measurements), origin_id, origin_xy)
    return SolvedFloor(list(measurements), row_numbers, origin_id, result, dict(given))


def apply_survey(floor: Floor, solved: SolvedFloor, decimals: int = 4) -> None:
    """Set the floor's measurements and its landmarks' solved positions (adding new ones).

    Landmarks the survey does not reach keep their place; orientations given with the
    measurements replace the landmarks' installed orientations. Positions are rounded to
    `decimals` (0.1 mm, as `SurveyResult.landmarks` stores them).
    """
    floor.measurements = list(solved.measurements)
    by_id = {lm.id: lm for lm in floor.landmarks}
    height = (
        floor.landmarks[0].height if floor.landmarks else Landmark.model_fields["height"].default
    )
    for landmark_id, (x, y) in sorted(solved.result.positions.items()):
        x, y = round(x, decimals), round(y, decimals)
        landmark = by_id.get(landmark_id)
        if landmark is None:
            landmark = Landmark(id=landmark_id, x=x, y=y, height=height)
            floor.landmarks.append(landmark)
        landmark.x, landmark.y = x, y
        if landmark_id in solved.orientations:
            landmark.orientation = solved.orientations[landmark_id]


def floor_survey_problems(floor: Floor) -> list[tuple[int, str]]:
    """(measurement index, message) for each survey problem of the floor's measurements, as
    map validation reports them; none when the floor has no measurements."""
    if not floor.measurements:
        return []
    return survey_floor(floor, floor.measurements).unfit()
