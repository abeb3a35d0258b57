"""The building map: floors, ceiling landmarks, key points, paths, stations, elevators, doors.

These pydantic models are the map file format (YAML in `maps/buildings/`) and the map the
server sends to robots. Coordinates are metres, angles degrees.

Frames (paper 3.1, eqs. 1-4): a landmark's and a node's `x, y` are relative to its floor's
start point; the floor's `reference` (X_rF, Y_rF) places that frame in one building frame.
Robot poses are reported in the building frame (eqs. 6-7): floor-local + reference.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, Strict

# Numbers must be JSON/YAML numbers: pydantic's lax mode would read true/false as 1/0 and
# "2" as 2, which the JSON Schema of the map does not allow.
Int = Annotated[int, Strict()]
Number = Annotated[float, Strict()]

# "cabin": the point inside an elevator car, under the cabin landmark, as seen from one floor.
NodeKind = Literal["key", "station", "charger", "elevator_entry", "door", "cabin"]
PathKind = Literal["backbone", "subpath", "elevator"]
# "lab" stations accept both grasp and place; "grasp"/"place" only one of them.
StationKind = Literal["lab", "grasp", "place", "charger"]


class MapModel(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=False)


class Reference(MapModel):
    """Multifloor reference of a floor (eq. 4): where its start point lies in the building."""

    x: Number = 0.0
    y: Number = 0.0


class Landmark(MapModel):
    """A ceiling landmark. `id` is the StarGazer ID, unique in the whole building."""

    id: Int = Field(ge=0, le=65535)
    x: Number
    y: Number
    orientation: Number = Field(0.0, description="installed orientation theta_R, degrees")
    height: Number = Field(2.4, gt=0, description="ceiling height above the floor, metres")


class Measurement(MapModel):
    """A cart measurement between two neighbouring landmarks (eq. 2), in floor axes."""

    from_id: Int
    to_id: Int
    dx: Number
    dy: Number


class Node(MapModel):
    """A key point on the floor (backbone key point, station point, entry point, ...)."""

    id: str = Field(min_length=1, max_length=64)
    x: Number
    y: Number
    kind: NodeKind = "key"


class Path(MapModel):
    """A polyline through nodes of one floor, driven in either direction."""

    id: str = Field(min_length=1, max_length=64)
    kind: PathKind
    nodes: list[str] = Field(min_length=2)


class Station(MapModel):
    """A place a robot grasps, places or charges at; it sits on node `node`."""

    id: str = Field(min_length=1, max_length=64)
    name: str
    kind: StationKind = "lab"
    node: str
    heading: Number = Field(0.0, description="heading the robot faces at the station, degrees")


class Door(MapModel):
    """An automatic door on the stretch of `path` between nodes `a` and `b`."""

    id: str = Field(min_length=1, max_length=64)
    path: str
    a: str
    b: str
    controller: str | None = Field(None, description="host:port of its controller")


class Floor(MapModel):
    number: Int
    name: str = ""
    elevation: Number = Field(0.0, description="height of the floor in the 3D view, metres")
    reference: Reference = Field(default_factory=Reference)
    origin_landmark: Int | None = Field(
        None, description="landmark at the floor's start point (survey origin)"
    )
    landmarks: list[Landmark] = Field(default_factory=list)
    measurements: list[Measurement] = Field(default_factory=list)
    nodes: list[Node] = Field(default_factory=list)
    paths: list[Path] = Field(default_factory=list)
    stations: list[Station] = Field(default_factory=list)
    doors: list[Door] = Field(default_factory=list)


LabelSide = Literal["left", "right", "on"]
ButtonShape = Literal["round", "square", "rounded"]


class PanelProfile(MapModel):
    """How an elevator's cabin panel looks, so the robot reads it with what it knows (3.4.2).

    `labels` are the floors' labels as they appear on the panel (`-1`, `EG`, `B1`, `L`,
    ...); the robot asks for the label of its floor from here, never a guess, and reads only
    these labels (a closed vocabulary). `label_side` says where a label sits as seen by a
    person facing the panel (left of its button as ADA panels, right of it, or on it);
    None: not known. `reference_photo` is a photograph of the panel, relative to the map file.
    """

    labels: dict[int, Annotated[str, Field(min_length=1, max_length=8)]] = Field(
        min_length=1, description="floor number -> its label on the panel, e.g. 0 -> 'EG'"
    )
    label_side: LabelSide | None = Field(None, description="where a label sits: left, right, on")
    button_shape: ButtonShape | None = Field(None, description="round, square or rounded")
    reference_photo: str | None = Field(
        None, max_length=500, description="a photograph of the panel, relative to the map file"
    )


class Elevator(MapModel):
    """An elevator: an entry node per served floor and a landmark on the cabin ceiling.

    The cabin moves, so its landmark belongs to no floor: on each served floor the car's
    position is the `cabins` node (kind "cabin"), joined to the entry node by a path of kind
    "elevator". A cabin-landmark reading is placed at the cabin node of the floor the car is
    at (`Localizer.locate(..., floor_hint=...)`).
    """

    id: str = Field(min_length=1, max_length=64)
    name: str = ""
    entries: dict[int, str] = Field(description="floor number -> entry node id on that floor")
    cabins: dict[int, str] = Field(
        default_factory=dict, description="floor number -> cabin node id on that floor"
    )
    cabin_landmark: Int = Field(ge=0, le=65535, description="StarGazer ID of the cabin landmark")
    cabin_landmark_orientation: Number = Field(
        0.0, description="installed orientation of the cabin landmark, degrees"
    )
    cabin_landmark_clearance: Number = Field(
        1.3, description="metres between the sensor and the cabin landmark (paper: >= 1.1)"
    )
    cabin_depth: Number = Field(1.5, gt=0, description="metres from the entry point into the cabin")
    controller: str | None = Field(None, description="host:port of the automated controller")
    travel_time_per_floor: Number = Field(4.0, gt=0, description="seconds")
    door_time: Number = Field(3.0, gt=0, description="seconds the doors stay open")
    button_labels: dict[int, str] = Field(
        default_factory=dict, description="floor number -> label on the panel, e.g. 0 -> 'G'"
    )
    panel: PanelProfile | None = Field(
        None, description="the cabin panel's profile: labels as they appear, their side, shape"
    )

    def panel_label(self, floor: int) -> str:
        """The label of `floor` on the cabin panel: the panel profile's, else
        `button_labels`', else the number."""
        if self.panel is not None and floor in self.panel.labels:
            return self.panel.labels[floor]
        return self.button_labels.get(floor, str(floor))


class Building(MapModel):
    name: str
    floors: list[Floor] = Field(min_length=1)
    elevators: list[Elevator] = Field(default_factory=list)
