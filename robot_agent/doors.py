"""Automatic doors on the route, opened before the robot reaches them (paper 2: the MFS
controls the automated doors on the robot's path).

A door of the map sits halfway between its path's nodes `a` and `b`. The ITMS stops
`door_lookahead_m` before it, faces it and asks `DoorOpener.open`: a door with a controller
gets `OPEN` and is watched through its `STATUS` until it answers `open`; a door without one
(it opens by a motion sensor) is watched with the front ultrasonic sensor until the range
reaches past the door. Each try waits `door_open_timeout_s` on the robot's clock; after
`door_tries` the door counts as shut and the job fails with `door_failure`.
"""

from __future__ import annotations

import asyncio
import logging
import math
from dataclasses import dataclass

from maps.index import BuildingIndex
from maps.model import Door
from robot_agent.localization import normalize_angle
from robot_agent.navigation import Navigator
from robot_agent.rmc import DoorControllerClient, RmcClient, RmcConnectionError, RmcError
from robot_agent.settings import AgentSettings, controller_address

log = logging.getLogger("labfleet.doors")

Point = tuple[float, float]
SONAR_MARGIN_M = 0.3  # an open doorway reads at least this far past the door plane


class DoorShut(Exception):
    """The door stayed shut through every try; the message says how long was waited."""


@dataclass(frozen=True, slots=True)
class DoorOnRoute:
    """A door between two consecutive route nodes, with its centre in the building frame."""

    door: Door
    centre: Point


def doors_by_stretch(index: BuildingIndex) -> dict[tuple[int, frozenset[str]], DoorOnRoute]:
    """(floor, {node a, node b}) -> the door on that stretch, for every door of the map."""
    found: dict[tuple[int, frozenset[str]], DoorOnRoute] = {}
    for floor in index.building.floors:
        for door in floor.doors:
            a, b = index.node(floor.number, door.a), index.node(floor.number, door.b)
            if a is None or b is None:
                continue
            centre = ((a.x + b.x) / 2, (a.y + b.y) / 2)
            found[(floor.number, frozenset((door.a, door.b)))] = DoorOnRoute(door, centre)
    return found


def approach_point(start: Point, centre: Point, lookahead_m: float) -> Point:
    """The point `lookahead_m` before the door centre on the stretch from `start`
    (`start` itself when the stretch before the door is shorter than that)."""
    length = math.dist(start, centre)
    if length <= lookahead_m:
        return start
    f = (length - lookahead_m) / length
    return (start[0] + f * (centre[0] - start[0]), start[1] + f * (centre[1] - start[1]))


class DoorOpener:
    """Opens one door ahead of the robot; raises DoorShut when it stays shut."""

    def __init__(self, rmc: RmcClient, nav: Navigator, settings: AgentSettings) -> None:
        self.rmc = rmc
        self.nav = nav
        self.settings = settings

    async def open(self, ahead: DoorOnRoute) -> None:
        """Face the door, open it and wait until it is open (tries, timeouts from settings)."""
        pose = await self.nav.fix()
        facing = math.degrees(math.atan2(ahead.centre[1] - pose.y, ahead.centre[0] - pose.x))
        turn = normalize_angle(facing - pose.theta)
        if abs(turn) > self.settings.heading_tolerance_deg:
            await self.nav.rotate(turn)
        distance = math.dist((pose.x, pose.y), ahead.centre)
        address = controller_address(self.settings, ahead.door.id, ahead.door.controller)
        s = self.settings
        for attempt in range(1, s.door_tries + 1):
            if address is None:
                opened = await self._watch_sonar(distance, s.door_open_timeout_s)
            else:
                opened = await self._open_by_controller(ahead.door.id, address)
            if opened:
                log.info("door %s is open (try %d)", ahead.door.id, attempt)
                return
            log.warning("door %s still shut after try %d", ahead.door.id, attempt)
        raise DoorShut(
            f"door {ahead.door.id} stayed shut: {s.door_tries} tries of "
            f"{s.door_open_timeout_s:.0f} s"
        )

    async def _open_by_controller(self, door_id: str, address: tuple[str, int]) -> bool:
        client = DoorControllerClient()
        try:
            await client.connect(*address)
            await client.open()
            started = await self.rmc.clock()
            while await self.rmc.clock() - started < self.settings.door_open_timeout_s:
                if await client.status() == "open":
                    return True
                await asyncio.sleep(0.02)
        except (OSError, RmcError, RmcConnectionError) as exc:
            log.warning("door %s controller: %s", door_id, exc)
        finally:
            await client.close()
        return False

    async def _watch_sonar(self, distance_m: float, timeout_s: float) -> bool:
        """A door without a controller: open once the sonar reads past the door plane."""
        started = await self.rmc.clock()
        while await self.rmc.clock() - started < timeout_s:
            if await self.rmc.sonar() > distance_m + SONAR_MARGIN_M:
                return True
            await asyncio.sleep(0.02)
        return False
