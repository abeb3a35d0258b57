"""The simulated Robot Motion Center (paper 3.5): one TCP server per robot.

It speaks docs/rmc-protocol.md. Several connections may be open at once; a `STOP` on one
ends a `MOVE`/`ROTATE` in flight on another (the client keeps a second connection for it).
"""

from __future__ import annotations

import asyncio
from typing import TYPE_CHECKING

from robot_agent.sim.errors import ArmError, Unavailable
from robot_agent.sim.lines import BadRequest, Connections, arity, number, serve_lines
from robot_agent.sim.robot import MotionError, SimRobot

if TYPE_CHECKING:  # the world starts these servers: no import back at run time
    from robot_agent.sim.world import World

USAGE = {
    "PING": "PING",
    "MOVE": "MOVE <metres> <speed m/s>",
    "ROTATE": "ROTATE <degrees>",
    "STOP": "STOP",
    "SGM": "SGM",
    "SONAR": "SONAR",
    "POWER": "POWER",
    "GRASP": "GRASP",
    "PLACE": "PLACE",
    "GRIPPER": "GRIPPER",
    "ARM": "ARM PRESS <x> <y> <z>",
    "CAMERA": "CAMERA <entry|panel>",
    "TRUTH": "TRUTH",
    "TIME": "TIME",
}


class RmcHandler:
    """Answers one robot's requests against the world."""

    def __init__(self, world: World, robot: SimRobot) -> None:
        self.world = world
        self.robot = robot

    async def __call__(self, words: list[str]) -> str | bytes:
        command = words[0].upper()
        if command not in USAGE:
            raise BadRequest(f"unknown request {words[0][:20]!r}")
        if command != "ARM":
            arity(words, USAGE[command].count("<"), USAGE[command])
        method = getattr(self, "do_" + command.lower())
        return await method(words[1:])

    async def do_ping(self, _args: list[str]) -> str:
        return "OK PONG"

    async def do_time(self, _args: list[str]) -> str:
        """The robot's monotonic clock: world seconds in the simulator."""
        return f"OK TIME {self.world.clock.now():.4f}"

    async def do_move(self, args: list[str]) -> str:
        distance = number(args[0], "metres")
        speed = number(args[1], "speed")
        if speed <= 0:
            raise BadRequest("speed must be positive")
        if abs(distance) > 1000:
            raise BadRequest("metres out of range (|d| <= 1000)")
        try:
            moved = await self.robot.move(distance, speed, self.world)
        except MotionError as exc:
            if exc.code == "busy":
                return f"ERR busy {exc}"
            return f"ERR {exc.code} {exc.moved:.4f} {exc}"
        return f"OK MOVED {moved:.4f}"

    async def do_rotate(self, args: list[str]) -> str:
        degrees = number(args[0], "degrees")
        if abs(degrees) > 3600:
            raise BadRequest("degrees out of range (|deg| <= 3600)")
        try:
            turned = await self.robot.rotate(degrees, self.world)
        except MotionError as exc:
            return f"ERR {exc.code} {exc}"
        return f"OK ROTATED {turned:.3f}"

    async def do_stop(self, _args: list[str]) -> str:
        self.robot.stop_requested = True
        # Reply once the motion has really ended, so the caller sees a standing robot.
        while self.robot.in_motion:
            await asyncio.sleep(0)
            await self.world.clock.sleep(self.world.settings.step)
        return "OK STOPPED"

    async def do_sgm(self, _args: list[str]) -> str:
        return "OK " + self.world.stargazer_line(self.robot)

    async def do_sonar(self, _args: list[str]) -> str:
        return f"OK SONAR {self.world.sonar(self.robot):.3f}"

    async def do_power(self, _args: list[str]) -> str:
        main, aux, charging = self.world.power(self.robot)
        return f"OK POWER {main:.2f} {aux:.2f} {int(charging)}"

    async def do_grasp(self, _args: list[str]) -> str:
        return await self._arm(grasp=True)

    async def do_place(self, _args: list[str]) -> str:
        return await self._arm(grasp=False)

    async def _arm(self, grasp: bool) -> str:
        if self.robot.in_motion:
            return "ERR busy the robot is moving"
        try:
            await self.world.arm_transfer(self.robot, grasp)
        except ArmError as exc:
            return f"ERR arm_failure {exc}"
        return "OK GRASPED" if grasp else "OK PLACED"

    async def do_gripper(self, _args: list[str]) -> str:
        """Whether the gripper holds a plate (a real H20 arm knows it from its gripper)."""
        return f"OK GRIPPER {int(self.robot.holding)}"

    async def do_arm(self, args: list[str]) -> str:
        if len(args) != 4 or args[0].upper() != "PRESS":
            raise BadRequest(f"usage: {USAGE['ARM']}")
        x, y, z = (number(a, axis) for a, axis in zip(args[1:], "xyz", strict=True))
        if self.robot.in_motion:
            return "ERR busy the robot is moving"
        try:
            await self.world.press(self.robot, x, y, z)
        except ArmError as exc:
            return f"ERR arm_failure {exc}"
        return "OK PRESSED"

    async def do_camera(self, args: list[str]) -> str | bytes:
        name = args[0].lower()
        if name not in ("entry", "panel"):
            raise BadRequest(f"usage: {USAGE['CAMERA']}")
        try:
            png, npy = self.world.camera(self.robot, name)
        except Unavailable as exc:
            return f"ERR unavailable {exc}"
        return f"OK FRAME {len(png)}\n".encode() + png + f"OK DEPTH {len(npy)}\n".encode() + npy

    async def do_truth(self, _args: list[str]) -> str:
        r = self.robot
        return f"OK TRUTH {r.x:.4f} {r.y:.4f} {r.theta:.3f} {r.floor}"


async def serve_rmc(
    world: World, robot: SimRobot, host: str, port: int, connections: Connections | None = None
) -> asyncio.Server:
    """Start the RMC server of `robot` on (host, port)."""
    return await serve_lines(RmcHandler(world, robot), host, port, connections or world.connections)
