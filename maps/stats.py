"""How many paths a map editor authors: backbone method versus static paths (paper Table 1).

Static paths join every ordered pair of stations: `N * (N - 1)` (3.3.2). The backbone method
needs the backbones plus the subpaths (each serving two stations, so about `N / 2`).
Counting rule for elevators: on one floor the elevator path is not counted (it leads off the
floor); for a building each elevator counts once, because its entry-to-cabin paths on the
served floors are one "elevator path" in the paper's sense. With this rule the sample
building gives the paper's numbers: floor 2, 8 stations: 56 vs 5 (1 backbone + 4
subpaths); both floors, 12 stations: 132 vs 9 (2 backbones + 6 subpaths + 1 elevator).
"""

from __future__ import annotations

from dataclasses import dataclass

from maps.model import Building, Floor


@dataclass(frozen=True, slots=True)
class PathCounts:
    scope: str  # "floor 2" or "building"
    stations: int
    backbones: int
    subpaths: int
    elevator_paths: int

    @property
    def static_paths(self) -> int:
        """Paths the static method needs: N * (N - 1)."""
        return self.stations * (self.stations - 1)

    @property
    def backbone_paths(self) -> int:
        """Paths the backbone method needs."""
        return self.backbones + self.subpaths + self.elevator_paths


def floor_path_counts(floor: Floor) -> PathCounts:
    """Counts for one floor (its elevator paths are not counted, see the module text)."""
    return PathCounts(
        scope=f"floor {floor.number}",
        stations=len(floor.stations),
        backbones=sum(p.kind == "backbone" for p in floor.paths),
        subpaths=sum(p.kind == "subpath" for p in floor.paths),
        elevator_paths=0,
    )


def building_path_counts(building: Building) -> PathCounts:
    """Counts for the whole building; each elevator counts as one elevator path."""
    floors = [floor_path_counts(f) for f in building.floors]
    return PathCounts(
        scope="building",
        stations=sum(c.stations for c in floors),
        backbones=sum(c.backbones for c in floors),
        subpaths=sum(c.subpaths for c in floors),
        elevator_paths=len(building.elevators),
    )


def path_counts(building: Building) -> list[PathCounts]:
    """One row per floor, then the building."""
    return [floor_path_counts(f) for f in building.floors] + [building_path_counts(building)]


def format_path_counts(rows: list[PathCounts]) -> str:
    """A table like the paper's Table 1."""
    lines = [f"{'scope':<10} {'stations':>8} {'static N*(N-1)':>15} {'backbone method':>16}"]
    for r in rows:
        detail = f"({r.backbones} backbone + {r.subpaths} subpath"
        detail += f" + {r.elevator_paths} elevator)" if r.elevator_paths else ")"
        lines.append(
            f"{r.scope:<10} {r.stations:>8} {r.static_paths:>15} {r.backbone_paths:>16}  {detail}"
        )
    return "\n".join(lines)
