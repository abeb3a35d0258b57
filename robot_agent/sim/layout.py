"""Where the physical things are: elevator shafts, cabins, buttons and doors from the map.

The map gives an elevator's entry node per floor (in front of the door) and its cabin node
(inside, under the cabin landmark). From them the simulator places, per floor, along the
direction entry -> cabin:

    entry ---- door (cabin node - 0.8 m) ---- cabin node ---- back wall (cabin node + 0.8 m)

The hall call button is on the door's wall, 0.65 m to the right of the door centre (as seen
by a robot facing the cabin), 1.1 m above the floor. The cabin panel is a plate on the back
wall centred 0.45 m right of centre and 1.0 m above the floor, facing a robot on the cabin
node that faces the back wall. Its buttons are laid out as `sim.panel_render` draws a panel
(ADA, 3.4.2): one column up to five served floors, else two, 9 cm apart; rows 5 cm apart,
the lowest floor at the bottom of the first column (labels per `Elevator.button_labels`,
else the floor number). `robot_agent.sim.camera` renders both from the camera's true pose.
Without a cabin node the cabin lies `cabin_depth` beyond the entry, continuing the
elevator path's last stretch. An automatic door sits halfway between its nodes `a` and
`b`, across the path, 1.2 m wide.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from maps.index import BuildingIndex, PlacedLandmark
from maps.model import Door, Elevator, Landmark
from robot_agent.sim.geometry import Wall, to_arm_frame, wall_across

CABIN_HALF_DEPTH = 0.8
CABIN_HALF_WIDTH = 0.6
ELEVATOR_DOOR_HALF_WIDTH = 0.45
HALL_BUTTON_LATERAL = -0.65
HALL_BUTTON_HEIGHT = 1.1
PANEL_LATERAL = -0.45
PANEL_CENTRE_HEIGHT = 1.0
PANEL_ROW_PITCH = 0.05
PANEL_COLUMN_PITCH = 0.09
PANEL_ONE_COLUMN_MAX = 5
AUTO_DOOR_HALF_WIDTH = 0.6


@dataclass(frozen=True, slots=True)
class Button:
    """A push button: world position (building frame) and height above the floor."""

    x: float
    y: float
    z: float

    def in_arm_frame(self, rx: float, ry: float, rtheta: float) -> tuple[float, float, float]:
        """This button in the arm frame of a robot at (rx, ry, rtheta)."""
        ax, ay = to_arm_frame(rx, ry, rtheta, self.x, self.y)
        return ax, ay, self.z


@dataclass(slots=True)
class Shaft:
    """One elevator on one floor: entry, cabin, door, back wall, hall and panel buttons."""

    elevator: str
    floor: int
    entry_x: float
    entry_y: float
    cabin_x: float
    cabin_y: float
    direction: float  # degrees, entry -> cabin
    door_s: float  # distance of the door plane from the entry
    back_s: float
    door_wall: Wall = field(init=False)
    back_wall: Wall = field(init=False)
    hall_button: Button = field(init=False)
    panel_floors: int = 1  # buttons on the cabin panel (the elevator's served floors)

    def __post_init__(self) -> None:
        self.door_wall = wall_across(
            *self.at(self.door_s, 0.0), self.direction, ELEVATOR_DOOR_HALF_WIDTH
        )
        self.back_wall = wall_across(*self.at(self.back_s, 0.0), self.direction, CABIN_HALF_WIDTH)
        self.hall_button = Button(*self.at(self.door_s, HALL_BUTTON_LATERAL), HALL_BUTTON_HEIGHT)

    def at(self, s: float, lateral: float) -> tuple[float, float]:
        """World point `s` metres from the entry towards the cabin, `lateral` to the left."""
        a = math.radians(self.direction)
        return (
            self.entry_x + s * math.cos(a) - lateral * math.sin(a),
            self.entry_y + s * math.sin(a) + lateral * math.cos(a),
        )

    def local(self, x: float, y: float) -> tuple[float, float]:
        """(s, lateral) of a world point in this shaft's frame."""
        return to_arm_frame(self.entry_x, self.entry_y, self.direction, x, y)

    def contains(self, x: float, y: float) -> bool:
        """Whether a robot centred at (x, y) is inside the cabin (past the door plane)."""
        s, lat = self.local(x, y)
        return self.door_s < s < self.back_s and abs(lat) < CABIN_HALF_WIDTH

    def in_doorway(self, x: float, y: float, radius: float) -> bool:
        """Whether a robot centred at (x, y) stands in the door (a closing door reopens)."""
        s, lat = self.local(x, y)
        return abs(s - self.door_s) < radius and abs(lat) < ELEVATOR_DOOR_HALF_WIDTH + radius

    def panel_button(self, order: int) -> Button:
        """The cabin button for the `order`-th served floor (0 = lowest)."""
        right, down = panel_button_offset(order, self.panel_floors)
        x, y = self.at(self.back_s, PANEL_LATERAL - right)
        return Button(x, y, PANEL_CENTRE_HEIGHT - down)

    def hall_button_wall(self) -> tuple[float, float, float, float]:
        """(x, y, z, facing) of the hall button as a wall point seen from the entry side."""
        return (self.hall_button.x, self.hall_button.y, self.hall_button.z, self.direction)

    def panel_wall(self) -> tuple[float, float, float, float]:
        """(x, y, z, facing) of the panel plate's centre, seen from inside the cabin."""
        x, y = self.at(self.back_s, PANEL_LATERAL)
        return (x, y, PANEL_CENTRE_HEIGHT, self.direction)


def panel_button_offset(order: int, count: int) -> tuple[float, float]:
    """(right, down) metres of the `order`-th of `count` floor buttons from the plate centre.

    The layout `sim.panel_render.render_panel_frame` draws: one column up to five floors,
    else two; the lowest floor at the bottom of the first column.
    """
    if not 0 <= order < count:
        raise ValueError(f"button {order} of a panel with {count} floors")
    columns = 1 if count <= PANEL_ONE_COLUMN_MAX else 2
    rows = -(-count // columns)
    width = columns * PANEL_COLUMN_PITCH + 0.05
    height = (rows + 1) * PANEL_ROW_PITCH + 0.04
    column, row = order // rows, rows - 1 - order % rows
    right = -width / 2 + 0.085 + column * PANEL_COLUMN_PITCH
    down = -height / 2 + 0.03 + row * PANEL_ROW_PITCH + PANEL_ROW_PITCH / 2
    return right, down


def _direction_from_path(index: BuildingIndex, floor: int, entry: str) -> float:
    """Heading of the last stretch of an elevator path arriving at `entry` (0 if none)."""
    for path in index.floors[floor].paths:
        if entry not in path.nodes:
            continue
        i = path.nodes.index(entry)
        other = path.nodes[i - 1] if i > 0 else path.nodes[i + 1]
        a, b = index.node(floor, other), index.node(floor, entry)
        if a is not None and b is not None and (a.x, a.y) != (b.x, b.y):
            return math.degrees(math.atan2(b.y - a.y, b.x - a.x))
    return 0.0


def shafts_of(index: BuildingIndex, elevator: Elevator) -> dict[int, Shaft]:
    """The elevator's shaft on each floor it serves (floors without an entry node are skipped)."""
    shafts: dict[int, Shaft] = {}
    for floor, entry_id in elevator.entries.items():
        entry = index.node(floor, entry_id)
        if entry is None:
            continue
        cabin_id = elevator.cabins.get(floor)
        cabin = index.node(floor, cabin_id) if cabin_id else None
        if cabin is not None and (cabin.x, cabin.y) != (entry.x, entry.y):
            direction = math.degrees(math.atan2(cabin.y - entry.y, cabin.x - entry.x))
            length = math.hypot(cabin.x - entry.x, cabin.y - entry.y)
        else:
            direction = _direction_from_path(index, floor, entry_id)
            length = elevator.cabin_depth
        door_s = max(0.45, length - CABIN_HALF_DEPTH)
        a = math.radians(direction)
        shafts[floor] = Shaft(
            elevator=elevator.id,
            floor=floor,
            entry_x=entry.x,
            entry_y=entry.y,
            cabin_x=entry.x + length * math.cos(a),
            cabin_y=entry.y + length * math.sin(a),
            direction=direction,
            door_s=door_s,
            back_s=max(length + CABIN_HALF_DEPTH, door_s + 2 * CABIN_HALF_DEPTH),
        )
    for shaft in shafts.values():
        shaft.panel_floors = len(shafts)
    return shafts


def cabin_landmark_on(
    index: BuildingIndex, elevator: Elevator, shaft: Shaft, sensor_height: float
) -> PlacedLandmark:
    """The cabin landmark as placed while the car is at `shaft.floor` (above the cabin node)."""
    ref = index.floors[shaft.floor].reference
    landmark = Landmark(
        id=elevator.cabin_landmark,
        x=shaft.cabin_x - ref.x,
        y=shaft.cabin_y - ref.y,
        orientation=elevator.cabin_landmark_orientation,
        height=elevator.cabin_landmark_clearance + sensor_height,
    )
    return PlacedLandmark(shaft.floor, landmark, ref.x, ref.y)


@dataclass(frozen=True, slots=True)
class DoorPlace:
    """An automatic door on a path: its floor, wall and centre."""

    door: Door
    floor: int
    wall: Wall


def doors_of(index: BuildingIndex) -> list[DoorPlace]:
    """Every automatic door of the building placed halfway between its two nodes."""
    places = []
    for floor in index.building.floors:
        for door in floor.doors:
            a, b = index.node(floor.number, door.a), index.node(floor.number, door.b)
            if a is None or b is None:
                continue
            direction = math.degrees(math.atan2(b.y - a.y, b.x - a.x))
            wall = wall_across((a.x + b.x) / 2, (a.y + b.y) / 2, direction, AUTO_DOOR_HALF_WIDTH)
            places.append(DoorPlace(door, floor.number, wall))
    return places
