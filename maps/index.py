"""Fast lookups over a building: landmark by StarGazer ID, node and station by id.

Built once per map version; every lookup is a dict access, so its cost does not grow with
the map (Algorithm 1 scans floors and landmarks; a dict gives the same answer in O(1)).
"""

from __future__ import annotations

from dataclasses import dataclass

from maps.model import Building, Elevator, Floor, Landmark, Node, Station


@dataclass(frozen=True, slots=True)
class PlacedLandmark:
    """A landmark with its floor and its floor's multifloor reference (eq. 4)."""

    floor: int
    landmark: Landmark
    ref_x: float
    ref_y: float

    @property
    def x(self) -> float:
        """Building-frame x of the landmark (x_R + x_FR)."""
        return self.landmark.x + self.ref_x

    @property
    def y(self) -> float:
        return self.landmark.y + self.ref_y


@dataclass(frozen=True, slots=True)
class PlacedNode:
    floor: int
    node: Node
    x: float  # building frame
    y: float


class BuildingIndex:
    """Read-only lookups over one `Building`."""

    def __init__(self, building: Building) -> None:
        self.building = building
        self.floors: dict[int, Floor] = {f.number: f for f in building.floors}
        self.landmarks: dict[int, PlacedLandmark] = {}
        self.nodes: dict[tuple[int, str], PlacedNode] = {}
        self.stations: dict[str, tuple[int, Station]] = {}
        self.elevators: dict[str, Elevator] = {e.id: e for e in building.elevators}
        self.floor_nodes: dict[int, list[PlacedNode]] = {f.number: [] for f in building.floors}
        self.cabin_landmarks: dict[int, Elevator] = {}
        # (cabin landmark id, floor) -> the cabin landmark placed over that floor's cabin node
        self._cabins: dict[tuple[int, int], PlacedLandmark] = {}
        for floor in building.floors:
            ref = floor.reference
            for lm in floor.landmarks:
                self.landmarks.setdefault(lm.id, PlacedLandmark(floor.number, lm, ref.x, ref.y))
            for node in floor.nodes:
                placed = PlacedNode(floor.number, node, node.x + ref.x, node.y + ref.y)
                self.nodes[(floor.number, node.id)] = placed
                self.floor_nodes[floor.number].append(placed)
            for station in floor.stations:
                self.stations.setdefault(station.id, (floor.number, station))
        for elevator in building.elevators:
            self.cabin_landmarks.setdefault(elevator.cabin_landmark, elevator)
            for floor_number, node_id in elevator.cabins.items():
                cabin = self.nodes.get((floor_number, node_id))
                if cabin is None:
                    continue
                # The cabin landmark sits over the cabin node, `clearance` above the sensor.
                landmark = Landmark(
                    id=elevator.cabin_landmark,
                    x=cabin.node.x,
                    y=cabin.node.y,
                    orientation=elevator.cabin_landmark_orientation,
                    height=elevator.cabin_landmark_clearance,
                )
                ref = self.floors[floor_number].reference
                self._cabins[(elevator.cabin_landmark, floor_number)] = PlacedLandmark(
                    floor_number, landmark, ref.x, ref.y
                )

    def landmark(self, landmark_id: int) -> PlacedLandmark | None:
        """The landmark with this StarGazer ID, or None when the map does not have it."""
        return self.landmarks.get(landmark_id)

    def node(self, floor: int, node_id: str) -> PlacedNode | None:
        return self.nodes.get((floor, node_id))

    def station(self, station_id: str) -> tuple[int, Station] | None:
        """(floor number, station) for a station id, or None."""
        return self.stations.get(station_id)

    def station_node(self, station_id: str) -> PlacedNode | None:
        found = self.stations.get(station_id)
        if found is None:
            return None
        floor, station = found
        return self.nodes.get((floor, station.node))

    def cabin_elevator(self, landmark_id: int) -> Elevator | None:
        """The elevator whose cabin carries this landmark, if any."""
        return self.cabin_landmarks.get(landmark_id)

    def cabin_landmark(self, landmark_id: int, floor: int) -> PlacedLandmark | None:
        """The cabin landmark `landmark_id` with the car at `floor`: placed over that floor's
        cabin node. None when it is no cabin landmark or its elevator has no cabin there."""
        return self._cabins.get((landmark_id, floor))
