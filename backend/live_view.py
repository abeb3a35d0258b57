"""Live 3D view of the building and the fleet with viser (one owner, started in lifespan).

Scene namespace: `/floors/<n>` (a frame at the floor's reference and elevation, eq. 4) with
`landmarks/<id>`, `paths/<id>`, `stations/<id>` and `elevators/<id>` below it in floor-local
coordinates; `/robots/<id>` in the building frame (eqs. 6-7) with `body` and `label`.
Each browser gets a floor selector that hides the other floors for that browser only
(client-scoped invisible frames shadow the shared floor frames).
"""

from __future__ import annotations

import asyncio
import itertools
import logging
import math
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np
import viser

from backend.fleet.hub import FleetHub
from maps.model import Building, Floor
from robot_agent.protocol import Pose

log = logging.getLogger(__name__)

PATH_COLORS = {"backbone": (40, 90, 220), "subpath": (40, 170, 80), "elevator": (230, 140, 20)}
STATION_COLORS = {
    "lab": (120, 60, 200),
    "grasp": (200, 60, 60),
    "place": (60, 120, 200),
    "charger": (240, 200, 0),
}
ALL_FLOORS = "All floors"


def yaw(theta_deg: float) -> tuple[float, float, float, float]:
    """Quaternion (wxyz) of a rotation by `theta_deg` about z."""
    half = math.radians(theta_deg) / 2
    return (math.cos(half), 0.0, 0.0, math.sin(half))


XYZ = tuple[float, float, float]
VIEW_FOV_DEG = 70.0  # viser's default vertical field of view is 75 degrees: framing holds


def framing(
    building: Building, floor: int | None = None, fov_deg: float = VIEW_FOV_DEG
) -> tuple[XYZ, XYZ]:
    """(camera position, look-at point) that shows a whole floor (or the whole building):
    every landmark and node inside the view cone of `fov_deg`.

    A floor is seen from 50 degrees above the horizontal; the building from 20 degrees,
    so that its floors (and their labels) stand apart on screen instead of piling up. The
    view opened on an empty patch before: the building appeared only after zooming out.
    """
    points = [
        (f.reference.x + x, f.reference.y + y, f.elevation + z)
        for f in building.floors
        if floor is None or f.number == floor
        for x, y, z in [
            *((lm.x, lm.y, lm.height) for lm in f.landmarks),
            *((n.x, n.y, 0.0) for n in f.nodes),
        ]
    ]
    if not points:
        return (10.0, -10.0, 10.0), (0.0, 0.0, 0.0)
    cloud = np.array(points)
    centre = (cloud.min(axis=0) + cloud.max(axis=0)) / 2
    radius = max(float(np.linalg.norm(cloud - centre, axis=1).max()), 2.0)
    distance = radius / math.sin(math.radians(fov_deg) / 2)
    tilt = math.radians(50.0 if floor is not None else 20.0)  # above the horizontal
    direction = np.array([0.0, -math.cos(tilt), math.sin(tilt)])
    position = centre + distance * direction
    return tuple(float(v) for v in position), tuple(float(v) for v in centre)  # type: ignore[return-value]


@dataclass(frozen=True)
class RobotMark:
    """What the view shows of one robot."""

    pose: Pose
    battery: float | None
    job: int | None


@dataclass(frozen=True)
class LiveFrame:
    """The fleet as the view draws it, copied on the event loop."""

    map_version: int | None
    building: Building | None
    robots: dict[str, RobotMark]


def live_frame(hub: FleetHub) -> LiveFrame:
    """Copy what the view needs from the hub (call on the event loop)."""
    robots = {}
    for robot_id, robot in hub.robots.live.items():
        if robot.pose is not None:
            job = hub.jobs.active_of(robot_id)
            robots[robot_id] = RobotMark(robot.pose, robot.battery_percent, job.id if job else None)
    current = hub.map
    return LiveFrame(
        current.version if current else None, current.building if current else None, robots
    )


class LiveView:
    """Owns the viser server and a thread of its own that draws the fleet.

    The thread copies the fleet from the event loop at most `rate_hz` times a second and
    changes only what moved: robot frames are moved, labels rewritten only when their text
    changes, the building redrawn on a new map version. Nothing is drawn on the event loop,
    and the view never misses a change: each pass draws the current state.
    """

    def __init__(self, hub: FleetHub, host: str, port: int, rate_hz: float = 5.0) -> None:
        self.hub = hub
        self.host = host
        self.requested_port = port
        self.rate_hz = rate_hz
        self.server: viser.ViserServer | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._map_version: int | None = None
        self._drawn: dict[str, RobotMark] = {}
        self._handles: dict[str, tuple[Any, Any, Any]] = {}  # robot -> frame, body, label
        self._building: Building | None = None
        self._elevation: dict[int, float] = {}
        self._floor_frames: dict[int, tuple[float, float, float]] = {}
        self._shadows: dict[int, dict[int, Any]] = {}  # client id -> floor -> handle

    @property
    def port(self) -> int:
        assert self.server is not None
        return self.server.get_port()

    async def start(self) -> None:
        self._loop = asyncio.get_running_loop()
        self.server = await asyncio.to_thread(
            viser.ViserServer, host=self.host, port=self.requested_port, verbose=False
        )
        self.server.gui.configure_theme(dark_mode=False)
        self.server.on_client_connect(self._client_connected)
        self.server.on_client_disconnect(lambda client: self._shadows.pop(client.client_id, None))
        await asyncio.to_thread(self.draw, live_frame(self.hub))
        self._thread = threading.Thread(target=self._follow, name="live-view", daemon=True)
        self._thread.start()
        log.info("live view (viser) on port %d", self.port)

    async def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            await asyncio.to_thread(self._thread.join, 5.0)
            self._thread = None
        if self.server is not None:
            await asyncio.to_thread(self.server.stop)
            self.server = None

    def _follow(self) -> None:
        """The view's thread: copy the fleet from the loop, draw what changed, repeat."""
        assert self._loop is not None
        while not self._stop.wait(1.0 / self.rate_hz):
            try:
                frame = asyncio.run_coroutine_threadsafe(self._copy(), self._loop).result(5.0)
                self.draw(frame)
            except Exception:  # the view must never take the server down
                if self._stop.is_set() or self._loop.is_closed():
                    return
                log.exception("live view could not draw the fleet")

    async def _copy(self) -> LiveFrame:
        return live_frame(self.hub)

    def draw(self, frame: LiveFrame) -> None:
        """Bring the scene to `frame`: building on a new version, robots that changed."""
        if frame.building is not None and frame.map_version != self._map_version:
            self.draw_building(frame.building)
            self._map_version = frame.map_version
            self._drawn = {}  # floors may have moved: place every robot again
        for robot_id, mark in frame.robots.items():
            if self._drawn.get(robot_id) != mark:
                self.draw_robot(robot_id, mark)
                self._drawn[robot_id] = mark

    # ------------------------------------------------------------ drawing

    def draw_building(self, building: Building) -> None:
        assert self.server is not None
        scene = self.server.scene
        with self.server.atomic():
            for number in self._floor_frames:
                scene.remove_by_name(f"/floors/{number}")
            self._floor_frames = {}
            self._elevation = {f.number: f.elevation for f in building.floors}
            for floor in building.floors:
                self._draw_floor(floor, building)
            self._building = building
            # New browsers (and "Reset view") start with the whole building in view.
            position, look_at = framing(building)
            self.server.initial_camera.position = position
            self.server.initial_camera.look_at = look_at

    def _draw_floor(self, floor: Floor, building: Building) -> None:
        assert self.server is not None
        scene = self.server.scene
        base = f"/floors/{floor.number}"
        position = (floor.reference.x, floor.reference.y, floor.elevation)
        self._floor_frames[floor.number] = position
        scene.add_frame(base, show_axes=False, position=position)
        nodes = {n.id: n for n in floor.nodes}
        for landmark in floor.landmarks:
            scene.add_box(
                f"{base}/landmarks/{landmark.id}",
                color=(90, 90, 90),
                dimensions=(0.3, 0.2, 0.02),
                position=(landmark.x, landmark.y, landmark.height),
                wxyz=yaw(landmark.orientation),
            )
        for path in floor.paths:
            points = [(nodes[n].x, nodes[n].y, 0.02) for n in path.nodes if n in nodes]
            if len(points) < 2:
                continue
            segments = np.array([[a, b] for a, b in itertools.pairwise(points)])
            scene.add_line_segments(
                f"{base}/paths/{path.id}",
                points=segments,
                colors=PATH_COLORS.get(path.kind, (0, 0, 0)),
                thickness=0.05 if path.kind == "backbone" else 0.03,
            )
        for station in floor.stations:
            node = nodes.get(station.node)
            if node is None:
                continue
            color = STATION_COLORS.get(station.kind, (0, 0, 0))
            scene.add_icosphere(
                f"{base}/stations/{station.id}",
                radius=0.15,
                color=color,
                position=(node.x, node.y, 0.15),
            )
            scene.add_label(
                f"{base}/stations/{station.id}/label", station.name, position=(0.0, 0.0, 0.3)
            )
        for elevator in building.elevators:
            entry = nodes.get(elevator.entries.get(floor.number, ""))
            if entry is not None:
                scene.add_box(
                    f"{base}/elevators/{elevator.id}",
                    color=(230, 140, 20),
                    dimensions=(1.2, 1.2, 0.05),
                    position=(entry.x, entry.y, 0.03),
                )

    def draw_robot(self, robot_id: str, mark: RobotMark) -> None:
        """Place robot `robot_id`; its handles are made once and then moved."""
        assert self.server is not None
        pose = mark.pose
        battery = f"{mark.battery:.0f} %" if mark.battery is not None else "? %"
        text = f"{robot_id} · {battery} · " + (f"job {mark.job}" if mark.job else "no job")
        position = (pose.x, pose.y, self._elevation.get(pose.floor, 0.0))
        handles = self._handles.get(robot_id)
        before = self._drawn.get(robot_id)
        scene = self.server.scene
        with self.server.atomic():
            if handles is None:
                frame = scene.add_frame(
                    f"/robots/{robot_id}", show_axes=False, position=position, wxyz=yaw(pose.theta)
                )
                body = self._add_body(robot_id, mark.job)
                label = scene.add_label(f"/robots/{robot_id}/label", text, position=(0, 0, 0.8))
                self._handles[robot_id] = (frame, body, label)
                return
            frame, body, label = handles
            frame.position = position
            frame.wxyz = yaw(pose.theta)
            if before is None or (before.job is None) != (mark.job is None):
                body = self._add_body(robot_id, mark.job)  # colour: busy or not
                self._handles[robot_id] = (frame, body, label)
            if label.text != text:
                label.text = text

    def _add_body(self, robot_id: str, job: int | None) -> Any:
        assert self.server is not None
        return self.server.scene.add_box(
            f"/robots/{robot_id}/body",
            color=(220, 50, 50) if job else (60, 60, 60),
            dimensions=(0.6, 0.45, 0.5),
            position=(0.0, 0.0, 0.25),
        )

    # ------------------------------------------------------------ per-browser floor selector

    def _client_connected(self, client: viser.ClientHandle) -> None:
        floors = [str(n) for n in sorted(self._elevation)]
        dropdown = client.gui.add_dropdown(
            "Floor", options=[ALL_FLOORS, *floors], initial_value=ALL_FLOORS
        )

        @dropdown.on_update
        def _(_event: Any) -> None:
            self._show_floor(client, dropdown.value)
            self._frame(client, None if dropdown.value == ALL_FLOORS else int(dropdown.value))

        self._frame(client, None)

    def _frame(self, client: viser.ClientHandle, floor: int | None) -> None:
        """Point this browser's camera at the floor it chose (or the whole building)."""
        if self._building is None:
            return
        position, look_at = framing(self._building, floor)
        with client.atomic():
            client.camera.position = position
            client.camera.look_at = look_at

    def _show_floor(self, client: viser.ClientHandle, choice: str) -> None:
        shadows = self._shadows.setdefault(client.client_id, {})
        for number, position in self._floor_frames.items():
            show = choice in (ALL_FLOORS, str(number))
            if show and number in shadows:
                shadows.pop(number).remove()
            elif not show and number not in shadows:
                shadows[number] = client.scene.add_frame(
                    f"/floors/{number}", show_axes=False, position=position, visible=False
                )
