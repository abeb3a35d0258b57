"""A simulated differential-drive robot: true pose, noisy motion, batteries, arm state.

`MOVE d v` takes |d|/v world seconds and runs in small steps so that sensors and other
robots see intermediate poses. Each MOVE has its own distance scale error and heading
drift, each ROTATE its own angle error (seeded), so odometry alone drifts and the agent
must correct with landmark readings (paper 3.2). A wall (closed door, cabin back wall)
stops the robot in front of it.
"""

from __future__ import annotations

import math
import random
from collections import deque
from dataclasses import dataclass, field
from typing import Protocol

from robot_agent.localization import normalize_angle
from robot_agent.sim.battery import Batteries
from robot_agent.sim.clock import WorldClock
from robot_agent.sim.geometry import Wall, first_contact
from robot_agent.sim.settings import SimSettings


class MotionError(Exception):
    """A motion that could not be done; `code` is the protocol's error code."""

    def __init__(self, code: str, message: str, moved: float = 0.0) -> None:
        super().__init__(message)
        self.code = code
        self.moved = moved


@dataclass(frozen=True, slots=True)
class PoseSample:
    t: float
    x: float
    y: float
    theta: float
    floor: int


class Surroundings(Protocol):
    """What a moving robot needs from the world."""

    clock: WorldClock
    settings: SimSettings

    def walls(self, robot: SimRobot) -> list[tuple[Wall, str]]:
        """Closed walls on the robot's floor, each with a name for error messages."""
        ...

    def moved(self, robot: SimRobot) -> None:
        """Called after every motion step (occupancy of cars)."""
        ...

    def settled(self, robot: SimRobot) -> None:
        """Called when a motion ends (docking on a charger)."""
        ...


@dataclass(slots=True)
class SimRobot:
    id: str
    floor: int
    x: float
    y: float
    theta: float
    batteries: Batteries
    seed: int
    charger: str | None = None
    holding: bool = False
    in_motion: bool = False
    stop_requested: bool = False
    track: deque[PoseSample] = field(default_factory=lambda: deque(maxlen=256))
    motion_rng: random.Random = field(init=False)
    sensor_rng: random.Random = field(init=False)
    arm_rng: random.Random = field(init=False)
    sensor_cache: tuple[int, str] | None = None
    bumps: int = 0  # moves a wall or a shut door stopped (a real robot would have hit it)

    def __post_init__(self) -> None:
        # Separate streams: a test that reads the sensor more often must not change the motion.
        self.motion_rng = random.Random(f"{self.seed}/{self.id}/motion")
        self.sensor_rng = random.Random(f"{self.seed}/{self.id}/sensor")
        self.arm_rng = random.Random(f"{self.seed}/{self.id}/arm")

    def record(self, t: float) -> None:
        """Remember the pose at world time `t` (sensors read poses from the past)."""
        self.track.append(PoseSample(t, self.x, self.y, self.theta, self.floor))

    def pose_at(self, t: float) -> PoseSample:
        """The true pose at world time `t`, interpolated between motion steps."""
        now = PoseSample(t, self.x, self.y, self.theta, self.floor)
        if not self.track or t >= self.track[-1].t:
            return now
        later = self.track[-1]
        for sample in reversed(self.track):
            if sample.t <= t:
                if sample.floor != later.floor or later.t <= sample.t:
                    return sample
                f = (t - sample.t) / (later.t - sample.t)
                return PoseSample(
                    t,
                    sample.x + f * (later.x - sample.x),
                    sample.y + f * (later.y - sample.y),
                    normalize_angle(sample.theta + f * normalize_angle(later.theta - sample.theta)),
                    sample.floor,
                )
            later = sample
        return self.track[0]

    def _step(self, env: Surroundings) -> float:
        """World seconds per motion step: `step`, but never shorter than `min_real_step` real."""
        s = env.settings
        return max(s.step, s.min_real_step * env.clock.speed)

    async def move(self, distance: float, speed: float, env: Surroundings) -> float:
        """Drive `distance` metres (negative: backwards) at `speed` m/s; returns odometry metres.

        Raises MotionError("blocked" | "battery_empty" | "busy") with the odometry moved.
        """
        if self.in_motion:
            raise MotionError("busy", "a motion is in progress")
        if self.batteries.main <= 0.0:
            raise MotionError("battery_empty", "main battery is empty")
        s = env.settings
        speed = min(speed, s.max_speed)
        scale = 1.0 + self.motion_rng.gauss(0.0, s.distance_sigma)
        drift = math.radians(self.motion_rng.gauss(0.0, s.drift_sigma))  # rad per metre
        duration = abs(distance) / speed
        true_total = distance * scale
        x0, y0, th0 = self.x, self.y, math.radians(self.theta)
        t0 = env.clock.now()
        self.in_motion, self.stop_requested = True, False
        self.batteries.charging = False
        self.record(t0)
        done = 0.0  # true metres so far (signed)
        try:
            while True:
                await env.clock.sleep(self._step(env))
                t = min(env.clock.now(), t0 + duration)
                finished = t >= t0 + duration
                target = true_total if finished else true_total * ((t - t0) / duration)
                # Constant heading drift along the way: an arc, integrated at its mid heading.
                heading = th0 + drift * abs(target)
                mid = th0 + drift * abs(target) / 2
                nx, ny = x0 + target * math.cos(mid), y0 + target * math.sin(mid)
                named = env.walls(self)
                frac, wall = first_contact(
                    self.x, self.y, nx, ny, [w for w, _ in named], s.robot_radius
                )
                if wall is not None:
                    target = done + frac * (target - done)
                    mid = th0 + drift * abs(target) / 2
                    nx, ny = x0 + target * math.cos(mid), y0 + target * math.sin(mid)
                    heading = th0 + drift * abs(target)
                self.batteries.update(t)
                self.batteries.drive(target - done)
                self.x, self.y, self.theta = nx, ny, normalize_angle(math.degrees(heading))
                done = target
                self.record(t)
                env.moved(self)
                if wall is not None:
                    name = next(n for w, n in named if w is wall)
                    self.bumps += 1
                    raise MotionError("blocked", f"by {name}", done / scale)
                if self.stop_requested or finished:
                    return done / scale
                if self.batteries.main <= 0.0:
                    raise MotionError("battery_empty", "main battery is empty", done / scale)
        finally:
            self.in_motion = False
            env.settled(self)

    async def rotate(self, degrees: float, env: Surroundings) -> float:
        """Turn in place by `degrees` (counter-clockwise positive); returns the gyro's degrees."""
        if self.in_motion:
            raise MotionError("busy", "a motion is in progress")
        s = env.settings
        true_total = degrees + self.motion_rng.gauss(0.0, s.rotation_sigma) * (1 if degrees else 0)
        duration = abs(degrees) / s.turn_rate
        th0 = self.theta
        t0 = env.clock.now()
        self.in_motion, self.stop_requested = True, False
        self.batteries.charging = False
        self.record(t0)
        try:
            while True:
                if duration > 0:
                    await env.clock.sleep(self._step(env))
                t = min(env.clock.now(), t0 + duration)
                finished = t >= t0 + duration
                frac = 1.0 if finished else (t - t0) / duration
                self.theta = normalize_angle(th0 + true_total * frac)
                self.record(t)
                env.moved(self)
                if self.stop_requested or finished:
                    return degrees * frac
        finally:
            self.in_motion = False
            env.settled(self)
