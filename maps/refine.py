"""Robot-assisted survey: offsets between landmarks read by working robots (eq. 2, 3.1).

The paper surveyed with a cart. Robots at work read the same offsets: fixed on landmark A,
a robot that drives a little (odometry) and fixes on landmark B has measured
`B - A = (robot - A) + odometry - (robot - B)`, with both `robot - landmark` vectors from
StarGazer readings in floor axes (eq. 5); the map's positions do not enter it. Agents keep
such readings (`PairReading`), the server aggregates them per landmark pair and robot
(`PairStats`, Welford's running mean and variance), and `suggest` compares them with the
map:

- an offset whose mean disagrees with the map's by more than `threshold_m` on at least
  `min_readings` readings is proposed as a correction, with its evidence (n, mean, SD);
- a landmark whose pairs all put it elsewhere (each neighbour held at its map position,
  the implied positions agreeing with each other within `threshold_m`) by more than
  `threshold_m`, on at least `min_readings` readings from at least `min_robots` robots, is
  flagged as moved, with the implied position proposed. Landmarks are flagged greedily, the
  best supported first; pairs with a flagged landmark are no evidence for the others.

Nothing here changes a map: suggestions are for a map editor to review and save.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from maps.index import BuildingIndex


@dataclass(frozen=True, slots=True)
class PairReading:
    """One offset from landmark `from_id` to `to_id` on `floor`, floor axes, metres."""

    floor: int
    from_id: int
    to_id: int
    dx: float
    dy: float


@dataclass(slots=True)
class PairStats:
    """Running mean and variance of one robot's readings of one landmark pair."""

    floor: int
    from_id: int
    to_id: int
    robot_id: str
    n: int = 0
    mean_dx: float = 0.0
    mean_dy: float = 0.0
    m2_dx: float = 0.0
    m2_dy: float = 0.0

    def add(self, dx: float, dy: float) -> None:
        """Welford's update with one reading."""
        self.n += 1
        d = dx - self.mean_dx
        self.mean_dx += d / self.n
        self.m2_dx += d * (dx - self.mean_dx)
        d = dy - self.mean_dy
        self.mean_dy += d / self.n
        self.m2_dy += d * (dy - self.mean_dy)

    @property
    def sd_dx(self) -> float:
        return math.sqrt(self.m2_dx / (self.n - 1)) if self.n > 1 else 0.0

    @property
    def sd_dy(self) -> float:
        return math.sqrt(self.m2_dy / (self.n - 1)) if self.n > 1 else 0.0

    def as_dict(self) -> dict[str, object]:
        return {
            "floor": self.floor,
            "from_id": self.from_id,
            "to_id": self.to_id,
            "robot_id": self.robot_id,
            "n": self.n,
            "mean_dx": self.mean_dx,
            "mean_dy": self.mean_dy,
            "sd_dx": self.sd_dx,
            "sd_dy": self.sd_dy,
        }

    @classmethod
    def from_dict(cls, row: dict[str, object]) -> PairStats:
        """Back from `as_dict` (the SD is turned back into the sum of squares)."""
        n = int(row["n"])  # type: ignore[arg-type]
        sd_dx, sd_dy = float(row.get("sd_dx", 0.0)), float(row.get("sd_dy", 0.0))  # type: ignore[arg-type]
        return cls(
            floor=int(row["floor"]),  # type: ignore[arg-type]
            from_id=int(row["from_id"]),  # type: ignore[arg-type]
            to_id=int(row["to_id"]),  # type: ignore[arg-type]
            robot_id=str(row["robot_id"]),
            n=n,
            mean_dx=float(row["mean_dx"]),  # type: ignore[arg-type]
            mean_dy=float(row["mean_dy"]),  # type: ignore[arg-type]
            m2_dx=sd_dx * sd_dx * (n - 1),
            m2_dy=sd_dy * sd_dy * (n - 1),
        )


class PairBook:
    """Readings aggregated per (floor, landmark pair, robot); a pair is kept lower ID first."""

    def __init__(self) -> None:
        self.stats: dict[tuple[int, int, int, str], PairStats] = {}

    def add(self, robot_id: str, reading: PairReading) -> None:
        floor, a, b, dx, dy = (
            reading.floor,
            reading.from_id,
            reading.to_id,
            reading.dx,
            reading.dy,
        )
        if a == b:
            return
        if a > b:
            a, b, dx, dy = b, a, -dx, -dy
        key = (floor, a, b, robot_id)
        stats = self.stats.get(key)
        if stats is None:
            stats = self.stats[key] = PairStats(floor, a, b, robot_id)
        stats.add(dx, dy)

    def add_all(self, robot_id: str, readings: Iterable[PairReading]) -> None:
        for reading in readings:
            self.add(robot_id, reading)

    def rows(self) -> list[dict[str, object]]:
        return [s.as_dict() for _, s in sorted(self.stats.items())]


@dataclass(frozen=True)
class Evidence:
    """The readings behind one pair or landmark: count, robots, mean and SD (metres)."""

    n: int
    robots: tuple[str, ...]
    mean_dx: float
    mean_dy: float
    sd_dx: float
    sd_dy: float


@dataclass(frozen=True)
class OffsetSuggestion:
    floor: int
    from_id: int
    to_id: int
    map_dx: float
    map_dy: float
    evidence: Evidence

    @property
    def disagreement_m(self) -> float:
        return math.hypot(self.evidence.mean_dx - self.map_dx, self.evidence.mean_dy - self.map_dy)


@dataclass(frozen=True)
class MovedLandmark:
    floor: int
    landmark_id: int
    map_x: float
    map_y: float
    x: float  # the implied position, floor frame
    y: float
    n: int
    robots: tuple[str, ...]
    neighbours: tuple[int, ...]
    spread_m: float  # how far the neighbours' implied positions lie apart

    @property
    def moved_m(self) -> float:
        return math.hypot(self.x - self.map_x, self.y - self.map_y)


@dataclass
class Suggestions:
    moved: list[MovedLandmark] = field(default_factory=list)
    offsets: list[OffsetSuggestion] = field(default_factory=list)


def _merge(stats: list[PairStats]) -> Evidence:
    """All robots' readings of one pair pooled (parallel variance formula)."""
    n = sum(s.n for s in stats)
    mean_dx = sum(s.n * s.mean_dx for s in stats) / n
    mean_dy = sum(s.n * s.mean_dy for s in stats) / n
    m2_dx = sum(s.m2_dx + s.n * (s.mean_dx - mean_dx) ** 2 for s in stats)
    m2_dy = sum(s.m2_dy + s.n * (s.mean_dy - mean_dy) ** 2 for s in stats)
    sd = (math.sqrt(m2_dx / (n - 1)), math.sqrt(m2_dy / (n - 1))) if n > 1 else (0.0, 0.0)
    robots = tuple(sorted({s.robot_id for s in stats}))
    return Evidence(n, robots, mean_dx, mean_dy, *sd)


def suggest(
    index: BuildingIndex,
    stats: Iterable[PairStats],
    threshold_m: float = 0.05,
    min_readings: int = 10,
    min_robots: int = 2,
) -> Suggestions:
    """Moved landmarks and offset corrections the readings support (see the module)."""
    pooled: dict[tuple[int, int, int], list[PairStats]] = {}
    for s in stats:
        pooled.setdefault((s.floor, s.from_id, s.to_id), []).append(s)
    pairs: dict[tuple[int, int, int], Evidence] = {}
    for key, group in pooled.items():
        floor, a, b = key
        pa, pb = index.landmark(a), index.landmark(b)
        if pa is None or pb is None or pa.floor != floor or pb.floor != floor:
            continue  # a landmark not (or no longer) in this map: nothing to compare
        pairs[key] = _merge(group)

    def local(landmark_id: int) -> tuple[float, float]:
        placed = index.landmark(landmark_id)
        assert placed is not None
        return placed.landmark.x, placed.landmark.y

    result = Suggestions()
    flagged: set[int] = set()
    while True:
        best: MovedLandmark | None = None
        for candidate in sorted({i for _, a, b in pairs for i in (a, b)} - flagged):
            found = _moved(candidate, pairs, flagged, local, threshold_m, min_readings, min_robots)
            if found is not None and (
                best is None or (found.n, found.moved_m) > (best.n, best.moved_m)
            ):
                best = found
        if best is None:
            break
        flagged.add(best.landmark_id)
        result.moved.append(best)
    for (floor, a, b), evidence in sorted(pairs.items()):
        if a in flagged or b in flagged or evidence.n < min_readings:
            continue  # explained by a moved landmark, or too little evidence
        (ax, ay), (bx, by) = local(a), local(b)
        offset = OffsetSuggestion(floor, a, b, bx - ax, by - ay, evidence)
        if offset.disagreement_m > threshold_m:
            result.offsets.append(offset)
    return result


def _moved(
    landmark_id: int,
    pairs: dict[tuple[int, int, int], Evidence],
    flagged: set[int],
    local: Callable[[int], tuple[float, float]],  # landmark id -> (x, y) on its floor
    threshold_m: float,
    min_readings: int,
    min_robots: int,
) -> MovedLandmark | None:
    implied: list[tuple[float, float, Evidence, int]] = []
    floor = None
    for (f, a, b), evidence in pairs.items():
        if landmark_id not in (a, b):
            continue
        other = b if a == landmark_id else a
        if other in flagged:
            continue
        ox, oy = local(other)
        sign = 1.0 if b == landmark_id else -1.0  # offsets are from a to b
        implied.append(
            (ox + sign * evidence.mean_dx, oy + sign * evidence.mean_dy, evidence, other)
        )
        floor = f
    if not implied or floor is None:
        return None
    n = sum(e.n for _, _, e, _ in implied)
    robots = tuple(sorted({r for _, _, e, _ in implied for r in e.robots}))
    if n < min_readings or len(robots) < min_robots:
        return None
    x = sum(ix * e.n for ix, _, e, _ in implied) / n
    y = sum(iy * e.n for _, iy, e, _ in implied) / n
    spread = max(math.hypot(ix - x, iy - y) for ix, iy, _, _ in implied)
    mx, my = local(landmark_id)
    moved = MovedLandmark(
        floor,
        landmark_id,
        mx,
        my,
        x,
        y,
        n,
        robots,
        tuple(sorted(o for *_, o in implied)),
        spread,
    )
    if moved.moved_m <= threshold_m or spread > threshold_m:
        return None
    return moved


def format_suggestions(suggestions: Suggestions, threshold_m: float) -> list[str]:
    """Lines for a map editor: each moved landmark, then each offset correction."""
    lines: list[str] = []
    for m in suggestions.moved:
        lines.append(
            f"moved: landmark {m.landmark_id} (floor {m.floor}) map ({m.map_x:.3f}, "
            f"{m.map_y:.3f}) -> proposed ({m.x:.3f}, {m.y:.3f}), {m.moved_m * 100:.1f} cm, "
            f"from {m.n} readings by {len(m.robots)} robots ({', '.join(m.robots)}) against "
            f"landmarks {', '.join(map(str, m.neighbours))} (spread {m.spread_m * 100:.1f} cm)"
        )
    for o in suggestions.offsets:
        e = o.evidence
        lines.append(
            f"offset: floor {o.floor} {o.from_id} -> {o.to_id}: map ({o.map_dx:.3f}, "
            f"{o.map_dy:.3f}), readings mean ({e.mean_dx:.3f}, {e.mean_dy:.3f}) SD "
            f"({e.sd_dx:.3f}, {e.sd_dy:.3f}), n {e.n} by {', '.join(e.robots)}; off by "
            f"{o.disagreement_m * 100:.1f} cm"
        )
    if not lines:
        lines.append(
            f"no suggestion: every pair agrees with the map within {threshold_m * 100:.0f} cm"
        )
    return lines
