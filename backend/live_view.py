"""Live 3D view of the building and the fleet with viser (one owner, started in lifespan).

Scene namespace: `/floors/<n>` (a frame at the floor's reference and elevation, eq. 4) with
`landmarks/<id>`, `paths/<id>`, `stations/<id>` and `elevators/<id>` below it in floor-local
coordinates; `/robots/<id>` in the building frame (eqs. 6-7) with `body` and `label`.
Each browser gets a floor selector that hides the other floors for that browser only
(client-scoped invisible frames shadow the shared floor frames).
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import math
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


class LiveView:
    """Owns the viser server; redraws the map on a new version, moves robots on state."""

    def __init__(self, hub: FleetHub, host: str, port: int) -> None:
        self.hub = hub
        self.host = host
        self.requested_port = port
        self.server: viser.ViserServer | None = None
        self._task: asyncio.Task[None] | None = None
        self._elevation: dict[int, float] = {}
        self._floor_frames: dict[int, tuple[float, float, float]] = {}
        self._shadows: dict[int, dict[int, Any]] = {}  # client id -> floor -> handle

    @property
    def port(self) -> int:
        assert self.server is not None
        return self.server.get_port()

    async def start(self) -> None:
        self.server = await asyncio.to_thread(
            viser.ViserServer, host=self.host, port=self.requested_port, verbose=False
        )
        self.server.gui.configure_theme(dark_mode=False)
        self.server.on_client_connect(self._client_connected)
        self.server.on_client_disconnect(lambda client: self._shadows.pop(client.client_id, None))
        if self.hub.map is not None:
            self.draw_building(self.hub.map.building)
        for robot in self.hub.robot_views():
            self.draw_robot(robot.id, robot.pose, robot.batteries, robot.current_job)
        self._task = asyncio.create_task(self._follow(), name="live-view")
        log.info("live view (viser) on port %d", self.port)

    async def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        if self.server is not None:
            await asyncio.to_thread(self.server.stop)
            self.server = None

    async def _follow(self) -> None:
        """Apply fleet events from the bus to the scene."""
        subscription = self.hub.bus.subscribe()
        try:
            while (event := await subscription.get()) is not None:
                try:
                    self._apply(event)
                except Exception:  # the view must never take the server down
                    log.exception("live view could not apply %s", event.get("type"))
        finally:
            self.hub.bus.unsubscribe(subscription)

    def _apply(self, event: dict[str, Any]) -> None:
        if event["type"] == "robot":
            robot = event["robot"]
            pose = Pose.model_validate(robot["pose"]) if robot.get("pose") else None
            self.draw_robot(robot["id"], pose, robot.get("batteries", []), robot.get("current_job"))
        elif event["type"] == "map" and self.hub.map is not None:
            self.draw_building(self.hub.map.building)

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

    def draw_robot(
        self, robot_id: str, pose: Pose | None, batteries: list[Any], job: int | None
    ) -> None:
        if self.server is None or pose is None:
            return
        percents = [b.percent if hasattr(b, "percent") else b["percent"] for b in batteries]
        battery = f"{min(percents):.0f} %" if percents else "? %"
        text = f"{robot_id} · {battery} · " + (f"job {job}" if job else "no job")
        z = self._elevation.get(pose.floor, 0.0)
        scene = self.server.scene
        with self.server.atomic():
            scene.add_frame(
                f"/robots/{robot_id}",
                show_axes=False,
                position=(pose.x, pose.y, z),
                wxyz=yaw(pose.theta),
            )
            scene.add_box(
                f"/robots/{robot_id}/body",
                color=(220, 50, 50) if job else (60, 60, 60),
                dimensions=(0.6, 0.45, 0.5),
                position=(0.0, 0.0, 0.25),
            )
            scene.add_label(f"/robots/{robot_id}/label", text, position=(0.0, 0.0, 0.8))

    # ------------------------------------------------------------ per-browser floor selector

    def _client_connected(self, client: viser.ClientHandle) -> None:
        floors = [str(n) for n in sorted(self._elevation)]
        dropdown = client.gui.add_dropdown(
            "Floor", options=[ALL_FLOORS, *floors], initial_value=ALL_FLOORS
        )

        @dropdown.on_update
        def _(_event: Any) -> None:
            self._show_floor(client, dropdown.value)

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
