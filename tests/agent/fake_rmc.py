"""A fake RMC for unit tests of the agent's job path: exact motion, scripted sensors.

No sockets, no noise, no simulator: the robot moves exactly as commanded, its StarGazer line
comes from the landmarks of a map (`reading_for_pose`, eqs. 5-7 inverted) unless a test
overrides it, and the clock advances with every motion and every question, so the agent's
polling loops end quickly. Every request is recorded in `calls`.
"""

from __future__ import annotations

import asyncio
import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

from maps.index import BuildingIndex, PlacedLandmark
from robot_agent.localization import Localizer, normalize_angle, reading_for_pose
from robot_agent.navigation import Navigator
from robot_agent.rmc import PowerReading, RmcError
from robot_agent.settings import AgentSettings
from robot_agent.stargazer import DEAD_ZONE, format_line

CLOCK_STEP_S = 0.25  # seconds the clock advances at each TIME


@dataclass
class FakeRmc:
    index: BuildingIndex
    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0
    floor: int = 2
    view_m: float = 1.25
    speed: float = 0.5
    now: float = 0.0
    holding: bool = False
    charging_at: tuple[float, float] | None = None  # charger position that gives current
    charger_gives_current: bool = True
    hidden: set[int] = field(default_factory=set)  # landmarks the sensor does not see
    multi_id_far_first: bool = False
    misread: dict[int, int] = field(default_factory=dict)  # true ID -> the ID the sensor sends
    # An automatic door across the x axis at `door_x` (floor 2): shut unless `door_open`.
    door_x: float | None = None
    door_open: Callable[[FakeRmc], bool] = lambda _rmc: True
    bumps: int = 0  # moves that crossed a shut door
    sonar_m: Callable[[FakeRmc], float] = lambda _rmc: 4.0
    calls: list[tuple[str, tuple[object, ...]]] = field(default_factory=list)
    grasp_error: RmcError | None = None
    placed_at: list[tuple[float, float]] = field(default_factory=list)

    # ------------------------------------------------------------------ motion

    async def move(self, metres: float, speed: float) -> float:
        self.calls.append(("move", (metres,)))
        t = math.radians(self.theta)
        before = self.x
        self.x += metres * math.cos(t)
        door = self.door_x
        if door is not None and min(before, self.x) < door < max(before, self.x):
            self.bumps += 0 if self.door_open(self) else 1
        self.y += metres * math.sin(t)
        self.now += abs(metres) / speed
        await asyncio.sleep(0)
        return metres

    async def rotate(self, degrees: float) -> float:
        self.calls.append(("rotate", (degrees,)))
        self.theta = normalize_angle(self.theta + degrees)
        self.now += abs(degrees) / 60.0
        return degrees

    async def clock(self) -> float:
        self.now += CLOCK_STEP_S
        return self.now

    async def sleep(self, seconds: float, poll_s: float = 0.02) -> None:
        self.now += seconds
        await asyncio.sleep(0)

    # ------------------------------------------------------------------ sensors

    def in_view(self) -> list[PlacedLandmark]:
        found = [
            (math.hypot(placed.x - self.x, placed.y - self.y), placed)
            for placed in self.index.landmarks.values()
            if placed.floor == self.floor and placed.landmark.id not in self.hidden
        ]
        near = sorted((d, placed.landmark.id, placed) for d, placed in found if d <= self.view_m)
        return [placed for _, _, placed in near]

    async def stargazer_line(self) -> str:
        visible = self.in_view()[:2]
        if not visible:
            return DEAD_ZONE
        if self.multi_id_far_first:
            visible.reverse()
        else:
            visible = visible[:1]
        readings = [reading_for_pose(v, self.x, self.y, self.theta) for v in visible]
        readings = [
            dataclasses.replace(r, landmark_id=self.misread.get(r.landmark_id, r.landmark_id))
            for r in readings
        ]
        return format_line(readings)

    async def sonar(self) -> float:
        """Metres to the shut door ahead (from the robot's front, radius 0.25), else 4."""
        if self.door_x is not None and not self.door_open(self):
            ahead = math.cos(math.radians(self.theta))
            if ahead > 0.9 and self.x < self.door_x:
                return self.door_x - self.x - 0.25
            if ahead < -0.9 and self.x > self.door_x:
                return self.x - self.door_x - 0.25
        return self.sonar_m(self)

    async def power(self) -> PowerReading:
        return PowerReading(80.0, 80.0, self.charging)

    @property
    def charging(self) -> bool:
        if self.charging_at is None or not self.charger_gives_current:
            return False
        return math.dist((self.x, self.y), self.charging_at) <= 0.05

    # ------------------------------------------------------------------ arm

    async def grasp(self) -> None:
        self.calls.append(("grasp", ()))
        if self.grasp_error is not None:
            raise self.grasp_error
        self.holding = True

    async def place(self) -> None:
        self.calls.append(("place", ()))
        self.placed_at.append((self.x, self.y))
        self.holding = False

    async def gripper(self) -> bool:
        return self.holding

    async def arm_press(self, x: float, y: float, z: float) -> None:
        self.calls.append(("press", (x, y, z)))

    async def camera(self, name: str) -> tuple[bytes, bytes]:
        self.calls.append(("camera", (name,)))
        return b"png", b"npy"

    def names(self) -> list[str]:
        return [name for name, _ in self.calls]


def settings(**changes: object) -> AgentSettings:
    """Agent settings for unit tests (fast door and docking timeouts)."""
    values: dict[str, object] = {
        "token": "test",
        "door_open_timeout_s": 2.0,
        "dock_current_wait_s": 1.0,
        **changes,
    }
    return AgentSettings(**values)


def navigator(rmc: FakeRmc, agent_settings: AgentSettings | None = None, **kw: object) -> Navigator:
    return Navigator(rmc, Localizer(rmc.index), agent_settings or settings(), **kw)  # type: ignore[arg-type]
