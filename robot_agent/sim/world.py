"""The simulated world: robots, StarGazer, elevators and doors on one clock, one process.

`World` owns all simulated state and answers what the servers ask ("move this robot",
"what does its StarGazer send"). Everything runs on one asyncio loop, so state changes never
race. `await world.start(host, port_base)` starts the element loops and the TCP servers
and returns the ports; `await world.close()` stops them.

Placement: each robot starts docked on its home charger (charging). Robots without a
charger given get one round-robin over the map's chargers, unused ones first; a robot whose
charger is already taken starts parked at the nearest free backbone key point on that floor,
not charging, and that charger is still its home.
"""

from __future__ import annotations

import asyncio
import contextlib
import io
import math
import random
from dataclasses import dataclass

import numpy as np

from maps.index import BuildingIndex, PlacedLandmark
from maps.model import Building, Station
from robot_agent.localization import normalize_angle
from robot_agent.sim import camera as sim_camera
from robot_agent.sim.battery import Batteries
from robot_agent.sim.clock import WorldClock
from robot_agent.sim.doors import SimDoor
from robot_agent.sim.elevator import SimElevator
from robot_agent.sim.errors import ArmError, Unavailable
from robot_agent.sim.geometry import Wall, ray_distance
from robot_agent.sim.layout import Button, cabin_landmark_on, doors_of, shafts_of
from robot_agent.sim.lines import Connections
from robot_agent.sim.robot import SimRobot
from robot_agent.sim.settings import SimSettings
from robot_agent.sim.stargazer import StarGazerModel


@dataclass(frozen=True, slots=True)
class RobotSpec:
    """A robot to create: its id, home charger (station id or None) and battery %.

    `start` = (floor, node id) puts it there instead of on its charger (tests, demos); a
    cabin node with the car at that floor puts it inside the car. `holding` starts it with a
    plate in its gripper (as after an agent restart mid-job).
    """

    id: str
    charger: str | None = None
    battery: float = 100.0
    start: tuple[int, str] | None = None
    heading: float = 0.0
    holding: bool = False


class World:
    """All simulated state of one building, on one clock."""

    def __init__(
        self, building: Building, robots: list[RobotSpec], settings: SimSettings | None = None
    ) -> None:
        self.settings = settings or SimSettings()
        self.clock = WorldClock(self.settings.speed)
        self.index = BuildingIndex(building)
        self.stargazer = StarGazerModel(self.index, self.settings)
        self.elevators: dict[str, SimElevator] = {}
        for i, elevator in enumerate(building.elevators):
            shafts = shafts_of(self.index, elevator)
            if not shafts:
                continue
            sim = SimElevator(
                elevator,
                shafts,
                self.clock,
                self.settings,
                random.Random(f"{self.settings.seed}/elevator/{i}"),
                doorway_occupied=self._doorway_occupied,
            )
            sim.on_arrival = lambda old, new, sim=sim: self._ride(sim, old, new)
            self.elevators[elevator.id] = sim
        self.doors: dict[str, SimDoor] = {
            place.door.id: SimDoor(
                place, self.clock, self.settings, robot_near=self._robot_near_door
            )
            for place in doors_of(self.index)
        }
        self.robots: dict[str, SimRobot] = {}
        self.start_nodes: dict[str, str] = {}
        self._place_robots(robots)
        self._tasks: list[asyncio.Task[None]] = []
        self._servers: list[asyncio.Server] = []
        self._frame_seq = 0
        # robot id -> ((elevator, car floor) of the ride, x, y) of its first panel frame
        self._occluded_spots: dict[str, tuple[tuple[str, int], float, float]] = {}
        self.connections = Connections()

    # ------------------------------------------------------------------ placement

    def chargers(self) -> list[tuple[int, Station]]:
        """The map's charger stations in map order, with their floors."""
        return [
            (floor.number, station)
            for floor in self.index.building.floors
            for station in floor.stations
            if station.kind == "charger"
        ]

    def _place_robots(self, specs: list[RobotSpec]) -> None:
        chargers = self.chargers()
        by_id = {station.id: (floor, station) for floor, station in chargers}
        taken: set[str] = set()
        round_robin = 0
        for spec in specs:
            if spec.id in self.robots:
                raise ValueError(f"robot {spec.id} given twice")
            if spec.charger is not None and spec.charger not in by_id:
                raise ValueError(f"robot {spec.id}: no charger station {spec.charger!r} in the map")
            home = spec.charger
            if home is None and chargers:
                free = [s.id for _, s in chargers if s.id not in taken]
                if free:
                    home = free[0]
                else:
                    home = chargers[round_robin % len(chargers)][1].id
                    round_robin += 1
            batteries = Batteries(self.settings, main=spec.battery, aux=spec.battery)
            if home is None:  # a map without chargers: start on the first node
                floor = self.index.building.floors[0]
                node = self.index.node(floor.number, floor.nodes[0].id)
                assert node is not None
                robot = SimRobot(
                    spec.id, floor.number, node.x, node.y, 0.0, batteries, self.settings.seed
                )
                self.start_nodes[spec.id] = node.node.id
            else:
                floor_number, station = by_id[home]
                node = self.index.node(floor_number, station.node)
                if node is None:
                    raise ValueError(
                        f"charger {home}: node {station.node!r} is not on floor {floor_number}"
                    )
                if home in taken:
                    node = self._parking_near(floor_number, node.x, node.y)
                robot = SimRobot(
                    spec.id,
                    floor_number,
                    node.x,
                    node.y,
                    station.heading,
                    batteries,
                    self.settings.seed,
                    home,
                )
                robot.batteries.charging = home not in taken
                taken.add(home)
                self.start_nodes[spec.id] = node.node.id
            if spec.start is not None:
                placed = self.index.node(*spec.start)
                if placed is None:
                    raise ValueError(
                        f"robot {spec.id}: no node {spec.start[1]!r} on floor {spec.start[0]}"
                    )
                robot.floor, robot.x, robot.y, robot.theta = (
                    placed.floor,
                    placed.x,
                    placed.y,
                    spec.heading,
                )
                robot.batteries.charging = False
                self.start_nodes[spec.id] = placed.node.id
            robot.holding = spec.holding
            self.robots[spec.id] = robot
            self.moved(robot)  # a robot placed in a car is one of its occupants

    def _parking_near(self, floor: int, x: float, y: float):  # -> PlacedNode
        occupied = [(r.x, r.y) for r in self.robots.values() if r.floor == floor]
        keys = [n for (f, _), n in self.index.nodes.items() if f == floor and n.node.kind == "key"]
        free = [n for n in keys if all(math.hypot(n.x - ox, n.y - oy) > 0.5 for ox, oy in occupied)]
        if not free:
            raise ValueError(f"no free backbone key point on floor {floor} to park a robot")
        return min(free, key=lambda n: math.hypot(n.x - x, n.y - y))

    # ------------------------------------------------------------------ surroundings

    def walls(self, robot: SimRobot) -> list[tuple[Wall, str]]:
        """Closed walls on the robot's floor: shut doors and the cabins' back walls."""
        found: list[tuple[Wall, str]] = []
        for elevator in self.elevators.values():
            shaft = elevator.shafts.get(robot.floor)
            if shaft is None:
                continue
            if not elevator.door_passable(robot.floor):
                found.append((shaft.door_wall, f"elevator door {elevator.id} floor {robot.floor}"))
            found.append((shaft.back_wall, f"cabin wall {elevator.id} floor {robot.floor}"))
        for door in self.doors.values():
            if door.place.floor == robot.floor and door.state != "open":
                found.append((door.place.wall, f"door {door.id}"))
        return found

    def moved(self, robot: SimRobot) -> None:
        for elevator in self.elevators.values():
            elevator.occupancy.set(robot.id, self.cabin_of(robot) is elevator)

    def settled(self, robot: SimRobot) -> None:
        robot.batteries.update(self.clock.now())
        robot.batteries.charging = self._docked(robot)

    def _docked(self, robot: SimRobot) -> bool:
        """On a charger that gives current (within `dock_tolerance` of its node)."""
        for floor, station in self.chargers():
            if station.id in self.settings.dead_chargers:
                continue
            node = self.index.node(floor, station.node)
            near = node is not None and floor == robot.floor
            if (
                near
                and math.hypot(node.x - robot.x, node.y - robot.y) <= self.settings.dock_tolerance
            ):
                return True
        return False

    def cabin_of(
        self,
        robot: SimRobot,
        x: float | None = None,
        y: float | None = None,
        floor: int | None = None,
    ) -> SimElevator | None:
        """The elevator whose car the robot is in (at its pose, or at the pose given)."""
        x = robot.x if x is None else x
        y = robot.y if y is None else y
        floor = robot.floor if floor is None else floor
        for elevator in self.elevators.values():
            shaft = elevator.shafts.get(floor)
            if shaft is not None and elevator.car_floor == floor and shaft.contains(x, y):
                return elevator
        return None

    def _ride(self, elevator: SimElevator, old: int, new: int) -> None:
        """The car moved from floor `old` to `new`: robots inside go with it."""
        before, after = elevator.shafts[old], elevator.shafts[new]
        now = self.clock.now()
        for robot in self.robots.values():
            if robot.floor == old and before.contains(robot.x, robot.y):
                s, lateral = before.local(robot.x, robot.y)
                robot.x, robot.y = after.at(s, lateral)
                robot.theta = normalize_angle(robot.theta + after.direction - before.direction)
                robot.floor = new
                robot.record(now)

    def _doorway_occupied(self, elevator: SimElevator) -> bool:
        shaft = elevator.shaft
        r = self.settings.robot_radius
        return any(
            robot.floor == elevator.car_floor and shaft.in_doorway(robot.x, robot.y, r)
            for robot in self.robots.values()
        )

    def _robot_near_door(self, door: SimDoor, distance: float) -> bool:
        wall = door.place.wall
        for robot in self.robots.values():
            if robot.floor != door.place.floor:
                continue
            if (
                abs(wall.signed_distance(robot.x, robot.y)) < distance
                and abs(wall.lateral(robot.x, robot.y)) < wall.half_width + distance
            ):
                return True
        return False

    # ------------------------------------------------------------------ sensors

    def stargazer_line(self, robot: SimRobot) -> str:
        """The latest StarGazer line: sampled at `sensor_rate`, from the pose at sample time."""
        sample = math.floor(self.clock.now() * self.settings.sensor_rate)
        if robot.sensor_cache is not None and robot.sensor_cache[0] == sample:
            return robot.sensor_cache[1]
        pose = robot.pose_at(sample / self.settings.sensor_rate)
        cabin: PlacedLandmark | None = None
        elevator = self.cabin_of(robot, pose.x, pose.y, pose.floor)
        if elevator is not None:
            cabin = cabin_landmark_on(
                self.index, elevator.elevator, elevator.shaft, self.settings.sensor_height
            )
        line = self.stargazer.line(pose.floor, pose.x, pose.y, pose.theta, robot.sensor_rng, cabin)
        robot.sensor_cache = (sample, line)
        return line

    def sonar(self, robot: SimRobot) -> float:
        """Front ultrasonic range in metres, from the robot's front (centre + radius)."""
        walls = [w for w, _ in self.walls(robot)]
        r = self.settings.robot_radius
        d = ray_distance(robot.x, robot.y, robot.theta, walls, self.settings.sonar_max + r) - r
        d += robot.sensor_rng.gauss(0.0, 0.005)
        return max(0.0, min(self.settings.sonar_max, d))

    def power(self, robot: SimRobot) -> tuple[float, float, bool]:
        """(main %, aux %, charging) now."""
        robot.batteries.update(self.clock.now())
        b = robot.batteries
        return b.main, b.aux, b.charging

    # ------------------------------------------------------------------ arm

    def _station_here(self, robot: SimRobot) -> Station | None:
        best, best_d = None, self.settings.station_tolerance
        for station_id, (floor, station) in self.index.stations.items():
            if floor != robot.floor or station.kind == "charger":
                continue
            node = self.index.station_node(station_id)
            if node is None:
                continue
            d = math.hypot(node.x - robot.x, node.y - robot.y)
            if d <= best_d:
                best, best_d = station, d
        return best

    async def arm_transfer(self, robot: SimRobot, grasp: bool) -> None:
        """GRASP (or PLACE) at the station the robot stands on; raises ArmError."""
        robot.batteries.update(self.clock.now())
        robot.batteries.arm_operation()
        await self.clock.sleep(self.settings.arm_time)
        station = self._station_here(robot)
        if station is None:
            raise ArmError(f"not at a station (within {self.settings.station_tolerance} m)")
        if (grasp and station.kind == "place") or (not grasp and station.kind == "grasp"):
            raise ArmError(f"station {station.id} does not accept {'grasp' if grasp else 'place'}")
        if grasp and robot.holding:
            raise ArmError("already holding a plate")
        if not grasp and not robot.holding:
            raise ArmError("nothing to place")
        if robot.arm_rng.random() < self.settings.fail_arm:
            raise ArmError("gripper fault (injected)")
        robot.holding = grasp

    def buttons_for(self, robot: SimRobot) -> list[tuple[Button, SimElevator, int]]:
        """Buttons the robot could press where it is: the panel inside a car, else hall buttons."""
        elevator = self.cabin_of(robot)
        if elevator is not None:
            shaft = elevator.shaft
            return [(shaft.panel_button(i), elevator, f) for i, f in enumerate(elevator.floors)]
        return [
            (e.shafts[robot.floor].hall_button, e, robot.floor)
            for e in self.elevators.values()
            if robot.floor in e.shafts
        ]

    async def press(self, robot: SimRobot, ax: float, ay: float, az: float) -> str:
        """Press at an arm-frame point; returns what was pressed or raises ArmError on a miss."""
        s = self.settings
        if math.hypot(ax, ay) > s.arm_reach or not 0.2 <= az <= 1.8 or ax <= 0:
            raise ArmError(f"out of reach ({ax:.3f}, {ay:.3f}, {az:.3f})")
        robot.batteries.update(self.clock.now())
        robot.batteries.arm_operation()
        await self.clock.sleep(s.press_time)
        best, best_d = None, s.press_tolerance
        for button, elevator, floor in self.buttons_for(robot):
            bx, by, bz = button.in_arm_frame(robot.x, robot.y, robot.theta)
            d = math.dist((bx, by, bz), (ax, ay, az))
            if d <= best_d:
                best, best_d = (elevator, floor), d
        if best is None:
            raise ArmError("missed: no button at that point")
        if robot.arm_rng.random() < s.fail_press:
            raise ArmError("missed (injected)")
        elevator, floor = best
        elevator.request(floor)
        return f"{elevator.id} {floor}"

    # ------------------------------------------------------------------ camera

    def camera(self, robot: SimRobot, name: str) -> tuple[bytes, bytes]:
        """PNG colour and .npy depth frames of the arm camera (`entry` or `panel`).

        Rendered from the camera's true pose (robot truth x the mount of `sim.camera`):
        `entry` looks at the door wall of the nearest elevator on the robot's floor with its
        hall button, `panel` at the back wall of the cabin the robot is in with the
        elevator's served floors' labels (a mirrored stream, as the paper's Kinect). Each
        request gets the next seed, so frames vary (light, noise) but a run is reproducible.
        A camera that does not face the wall sees a blank frame without depth.
        """
        try:
            import cv2

            from robot_agent.sim import panel_render as render
        except ImportError as exc:
            raise Unavailable(f"renderer not installed ({exc})") from None
        self._frame_seq += 1
        seed = self.settings.seed * 100_003 + self._frame_seq
        if name == "entry":
            shafts = [
                e.shafts[robot.floor] for e in self.elevators.values() if robot.floor in e.shafts
            ]
            if not shafts:
                raise Unavailable(f"no elevator on floor {robot.floor}")
            shaft = min(
                shafts, key=lambda sh: math.hypot(sh.entry_x - robot.x, sh.entry_y - robot.y)
            )
            pose = sim_camera.camera_from_wall(
                robot.x, robot.y, robot.theta, sim_camera.wall_to_world(*shaft.hall_button_wall())
            )
            if sim_camera.sees(pose):
                bgr, depth, _truth = render.render_entry_frame(seed, camera_from_wall=pose)
            else:
                bgr, depth = _blank_frame(seed)
        elif name == "panel":
            elevator = self.cabin_of(robot)
            if elevator is None:
                raise Unavailable("not in a cabin")
            labels = [elevator.label(f) for f in elevator.floors]
            panel = elevator.elevator.panel
            side = "on" if panel is not None and panel.label_side == "on" else "left"
            pose = sim_camera.camera_from_wall(
                robot.x,
                robot.y,
                robot.theta,
                sim_camera.wall_to_world(*elevator.shaft.panel_wall()),
            )
            if sim_camera.sees(pose):
                bgr, depth, _truth = render.render_panel_frame(
                    seed, labels, mirrored=True, label_position=side, camera_from_wall=pose
                )
                if self._panel_occluded(robot, elevator):
                    bgr = _occlude(bgr)
            else:
                bgr, depth = _blank_frame(seed)
                bgr, depth = bgr[:, ::-1], depth[:, ::-1]
        else:
            raise ValueError(f"unknown camera view {name!r} (entry|panel)")
        ok, png = cv2.imencode(".png", np.ascontiguousarray(bgr))
        if not ok:
            raise Unavailable("PNG encoding failed")
        buffer = io.BytesIO()
        np.save(buffer, np.ascontiguousarray(depth, dtype=np.float32))
        return png.tobytes(), buffer.getvalue()

    def _panel_occluded(self, robot: SimRobot, elevator: SimElevator) -> bool:
        """Whether a passenger stands between the camera and the panel: from where the
        robot took its first panel frame of this ride, while it has not moved 3 cm."""
        if not self.settings.panel_occluded_first:
            return False
        spot = self._occluded_spots.get(robot.id)
        ride = (elevator.id, elevator.car_floor)
        if spot is None or spot[0] != ride:
            spot = (ride, robot.x, robot.y)
            self._occluded_spots[robot.id] = spot
        return math.hypot(robot.x - spot[1], robot.y - spot[2]) < 0.03

    # ------------------------------------------------------------------ lifecycle

    async def start(
        self, host: str = "127.0.0.1", port_base: int = 0
    ) -> dict[str, dict[str, dict[str, object]]]:
        """Start element loops and TCP servers; returns the ports (the CLI's JSON line).

        With `port_base` 0 every server gets a free port; otherwise robots take
        `port_base, port_base+1, ...` in the given order, then elevators, then controlled doors.
        """
        from robot_agent.sim.controllers import serve_door_controller, serve_elevator_controller
        from robot_agent.sim.rmc_server import serve_rmc

        for elevator in self.elevators.values():
            self._tasks.append(asyncio.create_task(elevator.run(), name=f"elevator {elevator.id}"))
        for door in self.doors.values():
            self._tasks.append(asyncio.create_task(door.run(), name=f"door {door.id}"))
        counter = iter(range(10**6))

        def port() -> int:
            n = next(counter)
            return 0 if port_base == 0 else port_base + n

        info: dict[str, dict[str, dict[str, object]]] = {"robots": {}, "elevators": {}, "doors": {}}
        for robot in self.robots.values():
            server = await serve_rmc(self, robot, host, port())
            self._servers.append(server)
            info["robots"][robot.id] = {
                "port": _port_of(server),
                "charger": robot.charger,
                "start": self.start_nodes[robot.id],
                "floor": robot.floor,
            }
        for elevator in self.elevators.values():
            server = await serve_elevator_controller(self, elevator, host, port())
            self._servers.append(server)
            info["elevators"][elevator.id] = {
                "port": _port_of(server),
                "offline": self.settings.controller_offline,
            }
        for door in self.doors.values():
            entry: dict[str, object] = {
                "mode": "controller" if door.controlled else "auto",
                "port": None,
            }
            if door.controlled:
                server = await serve_door_controller(self, door, host, port())
                self._servers.append(server)
                entry["port"] = _port_of(server)
            info["doors"][door.id] = entry
        return info

    async def close(self) -> None:
        """Stop servers and element loops."""
        for server in self._servers:
            server.close()
        self.connections.close_all()
        for task in self._tasks:
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        for server in self._servers:
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(server.wait_closed(), timeout=1.0)
        self._servers.clear()
        self._tasks.clear()


def _blank_frame(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A featureless grey frame without depth: what the camera sees facing away from a wall."""
    rng = np.random.default_rng(seed)
    grey = rng.normal(float(rng.uniform(90, 160)), 3.0, (480, 640, 1)).clip(0, 255)
    bgr = np.repeat(grey.astype(np.uint8), 3, axis=2)
    return bgr, np.zeros((480, 640), np.float32)


def _port_of(server: asyncio.Server) -> int:
    return server.sockets[0].getsockname()[1]


def _occlude(bgr: np.ndarray) -> np.ndarray:
    """A passenger's dark, out-of-focus shoulder over most of the frame's middle."""
    out = bgr.copy()
    height, width = out.shape[:2]
    mask = np.zeros((height, width), np.float32)
    import cv2

    cv2.ellipse(mask, (width // 2, height), (int(0.45 * width), height), 0, 0, 360, 1.0, -1)
    mask = cv2.GaussianBlur(mask, (0, 0), 25)[:, :, None]
    return (out * (1 - mask) + 40 * mask).astype(np.uint8)
