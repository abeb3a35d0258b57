"""Generated buildings: the CELISCA-like sample map and large synthetic maps for benchmarks.

`python -m maps.generate` rewrites `maps/buildings/celisca.yaml`. Landmarks are placed along
every path at most `LANDMARK_SPACING_M` apart, so every point of a path is within half that
of a landmark, and installed at orientations cycling through 0, 90, 180, -90 (paper 3.1).
Each floor's first landmark sits at its start point (the survey origin), and the chain of
neighbouring-landmark measurements (eq. 2) is written too, so the survey can rebuild them.
"""

from __future__ import annotations

import itertools
import math
import pathlib

from maps.io import default_building_path, save_building
from maps.model import (
    Building,
    Door,
    Elevator,
    Floor,
    Landmark,
    Measurement,
    Node,
    NodeKind,
    PanelProfile,
    Path,
    PathKind,
    Reference,
    Station,
    StationKind,
)

LANDMARK_SPACING_M = 2.0
ORIENTATIONS = (0.0, 90.0, 180.0, -90.0)
_MERGE_M = 0.3  # a new landmark this close to an existing one is not installed


class FloorBuilder:
    """Builds one floor: nodes, paths, stations, and landmarks along the paths."""

    def __init__(self, number: int, first_landmark_id: int, **floor_fields: object) -> None:
        self.floor = Floor(number=number, **floor_fields)  # type: ignore[arg-type]
        self._next_id = first_landmark_id
        self._nodes: dict[str, Node] = {}

    def node(self, node_id: str, x: float, y: float, kind: NodeKind = "key") -> str:
        node = Node(id=node_id, x=round(x, 3), y=round(y, 3), kind=kind)
        self._nodes[node_id] = node
        self.floor.nodes.append(node)
        return node_id

    def station(
        self, station_id: str, name: str, x: float, y: float, kind: StationKind, heading: float
    ) -> str:
        node_kind: NodeKind = "charger" if kind == "charger" else "station"
        self.node(station_id, x, y, node_kind)
        self.floor.stations.append(
            Station(id=station_id, name=name, kind=kind, node=station_id, heading=heading)
        )
        return station_id

    def path(self, path_id: str, kind: PathKind, nodes: list[str], landmarks: bool = True) -> str:
        self.floor.paths.append(Path(id=path_id, kind=kind, nodes=nodes))
        if landmarks:
            for a, b in itertools.pairwise(nodes):
                self._landmarks_along(self._nodes[a], self._nodes[b])
        return path_id

    def _landmarks_along(self, a: Node, b: Node) -> None:
        length = math.hypot(b.x - a.x, b.y - a.y)
        pieces = max(1, math.ceil(length / LANDMARK_SPACING_M - 1e-9))
        for k in range(pieces + 1):
            t = k / pieces
            self._landmark_at(a.x + t * (b.x - a.x), a.y + t * (b.y - a.y))

    def _landmark_at(self, x: float, y: float) -> None:
        for lm in self.floor.landmarks:
            if math.hypot(lm.x - x, lm.y - y) < _MERGE_M:
                return
        count = len(self.floor.landmarks)
        lm = Landmark(
            id=self._next_id,
            x=round(x, 3),
            y=round(y, 3),
            orientation=ORIENTATIONS[count % len(ORIENTATIONS)],
        )
        self._next_id += 1
        if not self.floor.landmarks:
            self.floor.origin_landmark = lm.id
        elif self.floor.landmarks:
            prev = min(self.floor.landmarks, key=lambda o: math.hypot(o.x - x, o.y - y))
            self.floor.measurements.append(
                Measurement(
                    from_id=prev.id,
                    to_id=lm.id,
                    dx=round(lm.x - prev.x, 3),
                    dy=round(lm.y - prev.y, 3),
                )
            )
        self.floor.landmarks.append(lm)


def celisca_building() -> Building:
    """Two floors like the paper's CELISCA lab (Table 1: 8 stations on floor 2, 12 in all).

    Floor 2: a 25 m corridor (backbone) with 6 lab stations and 2 chargers on 4 subpaths,
    each subpath crossing the backbone at a key point and serving a station on either side;
    an automatic door on the backbone. Floor 3: a 23 m corridor with 4 stations on 2
    subpaths. Elevator E1 at the east end of both corridors; its shaft is at the same
    building-frame position on both floors although the floor references differ (eq. 4).
    """
    ref2, ref3 = Reference(x=10.0, y=5.0), Reference(x=12.0, y=5.0)
    shaft_x, shaft_y = 36.5, 5.0  # building frame

    f2 = FloorBuilder(2, 2101, name="2nd floor", elevation=0.0, reference=ref2)
    cab2 = (shaft_x - ref2.x, shaft_y - ref2.y)
    f2.node("f2_k0", 0.0, 0.0)
    f2.node("f2_k1", 3.0, 0.0)
    f2.node("f2_k2", 8.0, 0.0)
    f2.node("f2_k3", 14.0, 0.0)
    f2.node("f2_k4", 19.0, 0.0)
    f2.node("f2_lift", cab2[0] - 1.5, cab2[1], "elevator_entry")
    f2.node("f2_cabin", *cab2, "cabin")
    f2.path("f2_backbone", "backbone", ["f2_k0", "f2_k1", "f2_k2", "f2_k3", "f2_k4", "f2_lift"])
    f2.station("ch_2a", "Charger 2A", 3.0, -1.5, "charger", -90.0)
    f2.station("ch_2b", "Charger 2B", 3.0, 1.5, "charger", 90.0)
    f2.station("st_sample_prep", "Sample prep", 8.0, 2.0, "lab", 90.0)
    f2.station("st_liquid_handler", "Liquid handler", 8.0, -2.0, "lab", -90.0)
    f2.station("st_centrifuge", "Centrifuge", 14.0, 2.5, "lab", 90.0)
    f2.station("st_incubator", "Incubator", 14.0, -2.0, "lab", -90.0)
    f2.station("st_sealer", "Plate sealer", 19.0, 2.0, "lab", 90.0)
    f2.station("st_storage", "Plate storage", 19.0, -2.5, "lab", -90.0)
    f2.path("f2_sub_chargers", "subpath", ["ch_2a", "f2_k1", "ch_2b"])
    f2.path("f2_sub_prep", "subpath", ["st_sample_prep", "f2_k2", "st_liquid_handler"])
    f2.path("f2_sub_centrifuge", "subpath", ["st_centrifuge", "f2_k3", "st_incubator"])
    f2.path("f2_sub_sealer", "subpath", ["st_sealer", "f2_k4", "st_storage"])
    # The cabin landmark covers the car; no floor landmark inside the shaft.
    f2.path("f2_elevator", "elevator", ["f2_lift", "f2_cabin"], landmarks=False)
    f2.floor.doors.append(
        Door(id="D2", path="f2_backbone", a="f2_k2", b="f2_k3", controller="127.0.0.1:0")
    )

    f3 = FloorBuilder(3, 3101, name="3rd floor", elevation=4.0, reference=ref3)
    cab3 = (shaft_x - ref3.x, shaft_y - ref3.y)
    f3.node("f3_k0", 0.0, 0.0)
    f3.node("f3_k1", 6.0, 0.0)
    f3.node("f3_k2", 14.0, 0.0)
    f3.node("f3_lift", cab3[0] - 1.5, cab3[1], "elevator_entry")
    f3.node("f3_cabin", *cab3, "cabin")
    f3.path("f3_backbone", "backbone", ["f3_k0", "f3_k1", "f3_k2", "f3_lift"])
    f3.station("st_plate_reader", "Plate reader", 6.0, 2.0, "lab", 90.0)
    f3.station("st_lc_ms", "LC-MS", 6.0, -2.0, "lab", -90.0)
    f3.station("st_pcr", "PCR cycler", 14.0, 2.0, "lab", 90.0)
    f3.station("st_archive", "Sample archive", 14.0, -2.5, "lab", -90.0)
    f3.path("f3_sub_reader", "subpath", ["st_plate_reader", "f3_k1", "st_lc_ms"])
    f3.path("f3_sub_pcr", "subpath", ["st_pcr", "f3_k2", "st_archive"])
    f3.path("f3_elevator", "elevator", ["f3_lift", "f3_cabin"], landmarks=False)

    elevator = Elevator(
        id="E1",
        name="Main elevator",
        entries={2: "f2_lift", 3: "f3_lift"},
        cabins={2: "f2_cabin", 3: "f3_cabin"},
        cabin_landmark=1001,
        cabin_landmark_orientation=90.0,
        cabin_landmark_clearance=1.3,
        controller="127.0.0.1:0",
        button_labels={2: "2", 3: "3"},
        # The simulator's cabin panel: round buttons, each label left of its button (ADA).
        panel=PanelProfile(labels={2: "2", 3: "3"}, label_side="left", button_shape="round"),
        door_time=6.0,  # long enough for a robot to drive in; the light curtain does the rest
    )
    return Building(name="CELISCA (sample)", floors=[f2.floor, f3.floor], elevators=[elevator])


def synthetic_building(
    floors: int = 20,
    stations_per_floor: int = 50,
    elevators: int = 2,
    key_spacing_m: float = 4.0,
    landmarks: bool = True,
) -> Building:
    """A large building for benchmarks: per floor one straight backbone whose key points
    each carry a subpath with a station on either side, and `elevators` shafts spread
    along the corridor, each serving every floor.
    """
    keys = math.ceil(stations_per_floor / 2)
    corridor = keys * key_spacing_m
    shafts = [corridor * (k + 0.5) / elevators for k in range(elevators)]
    built: list[Floor] = []
    for f in range(floors):
        fb = FloorBuilder(f, 1 + f * 3000, name=f"floor {f}", elevation=4.0 * f)
        backbone = []
        made = 0
        positions = sorted(
            [(key_spacing_m * (k + 0.5), "key", k) for k in range(keys)]
            + [(x, "lift", e) for e, x in enumerate(shafts)]
        )
        for x, kind, k in positions:
            if kind == "lift":
                entry = fb.node(f"f{f}_lift{k}", x, 0.0, "elevator_entry")
                fb.node(f"f{f}_cabin{k}", x, -1.5, "cabin")
                backbone.append(entry)
                continue
            key = fb.node(f"f{f}_k{k}", x, 0.0)
            backbone.append(key)
            side = []
            for sign in (1, -1):
                if made < stations_per_floor:
                    sid = f"st_{f}_{made}"
                    fb.station(sid, f"Station {f}.{made}", x, 2.0 * sign, "lab", 90.0 * sign)
                    side.append(sid)
                    made += 1
            if side:
                fb.floor.paths.append(
                    Path(id=f"f{f}_sub{k}", kind="subpath", nodes=[side[0], key, *side[1:]])
                )
        fb.path(f"f{f}_backbone", "backbone", backbone, landmarks=landmarks)
        if landmarks:
            for path in fb.floor.paths:
                if path.kind == "subpath":
                    for a, b in zip(path.nodes, path.nodes[1:], strict=False):
                        fb._landmarks_along(fb._nodes[a], fb._nodes[b])
        for e in range(elevators):
            fb.path(f"f{f}_elevator{e}", "elevator", [f"f{f}_lift{e}", f"f{f}_cabin{e}"], False)
        built.append(fb.floor)
    lifts = [
        Elevator(
            id=f"E{e + 1}",
            entries={f: f"f{f}_lift{e}" for f in range(floors)},
            cabins={f: f"f{f}_cabin{e}" for f in range(floors)},
            cabin_landmark=60000 + e,
            button_labels={f: str(f) for f in range(floors)},
        )
        for e in range(elevators)
    ]
    return Building(name=f"synthetic {floors}x{stations_per_floor}", floors=built, elevators=lifts)


def landmark_field(count: int, floors: int = 1, spacing_m: float = 2.0) -> Building:
    """A building of `count` landmarks on a square grid, spread over `floors` floors
    (for localization benchmarks; no paths)."""
    per_floor = math.ceil(count / floors)
    side = max(1, math.ceil(math.sqrt(per_floor)))
    built = []
    made = 0
    for f in range(floors):
        floor = Floor(number=f, reference=Reference(x=100.0 * f, y=-50.0 * f))
        for k in range(per_floor):
            if made == count:
                break
            floor.landmarks.append(
                Landmark(
                    id=made + 1,
                    x=spacing_m * (k % side),
                    y=spacing_m * (k // side),
                    orientation=ORIENTATIONS[k % 4] + (7.5 if k % 5 == 0 else 0.0),
                )
            )
            made += 1
        built.append(floor)
    return Building(name=f"landmark field {count}", floors=built)


def main() -> None:
    """Rewrite the shipped sample building."""
    path: pathlib.Path = default_building_path()
    save_building(celisca_building(), path)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
