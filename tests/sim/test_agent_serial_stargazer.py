"""The agent with its StarGazer on a serial port (issue 22, item 3), in the simulator.

The simulated robot's RMC answers `SGM` with garbage only (garbage_rate 1), so every fix
the robot gets comes down the serial cable: a pseudo-terminal that a task here writes the
sensor's lines into, made from the robot's true pose in the world (as the sensor on its
roof would read them), in pieces and with noise between them, as a real serial link
delivers them. The real agent (its loops, RMC client, navigator) runs against the world
and a small RRC.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import math
import random
from collections.abc import AsyncIterator
from pathlib import Path

from robot_agent import protocol as p
from robot_agent.agent import RobotAgent
from robot_agent.sim.settings import SimSettings
from robot_agent.sim.stargazer import StarGazerModel
from robot_agent.sim.world import World
from tests.serial_cable import SerialCable
from tests.sim.conftest import running_world
from tests.sim.fake_rrc import FakeRrc, fake_rrc
from tests.sim.test_agent_navigation import (
    assign,
    ended,
    events,
    home_and_charging,
    running_agent,
    with_far_station,
)


async def sensor_on_the_cable(world: World, cable: SerialCable, robot: str = "1A") -> None:
    """The robot's StarGazer: its reading at the true pose, about 100 times a real second
    (a 50x world: 2 a world second), each line in two writes, noise every fifth."""
    model = StarGazerModel(world.index, SimSettings())  # the sensor's own noise, no garbage
    rng = random.Random(5)
    sim = world.robots[robot]
    for k in itertools.count():
        line = model.line(sim.floor, sim.x, sim.y, sim.theta, rng)
        if k % 5 == 0:
            cable.write(b"\x00#\xffnoise\r\n")
        half = len(line) // 2
        cable.write(line[:half])
        await asyncio.sleep(0.005)
        cable.write(line[half:] + "\r\n")
        await asyncio.sleep(0.005)


@contextlib.asynccontextmanager
async def serial_scene(
    tmp_path: Path,
) -> AsyncIterator[tuple[World, FakeRrc, SerialCable, RobotAgent]]:
    """A world whose RMC sends only garbage lines, the sensor on a plugged cable, the RRC
    and the agent of 1A reading the cable (`--stargazer <path>`)."""
    building = with_far_station(door_controller=False)
    async with contextlib.AsyncExitStack() as stack:
        world, info = await stack.enter_async_context(
            running_world(building=building, garbage_rate=1.0)
        )
        cable = stack.enter_context(SerialCable(tmp_path / "stargazer"))
        cable.plug()
        sensor = asyncio.create_task(sensor_on_the_cable(world, cable))
        stack.callback(sensor.cancel)
        rrc = await stack.enter_async_context(fake_rrc(building))
        agent = await stack.enter_async_context(
            running_agent(rrc, info, stargazer_port=str(cable.path), stargazer_reopen_max_s=0.2)
        )
        yield world, rrc, cable, agent


async def state_after(
    rrc: FakeRrc, start: int, link: p.StarGazerLink, localized: bool = False
) -> p.State:
    """The first state from received message `start` on that reports the serial link as
    `link` (and, if `localized`, a pose)."""
    async with asyncio.timeout(20):
        while True:
            for m in rrc.received[start:]:
                linked = isinstance(m, p.State) and m.stargazer == link
                if linked and (m.pose is not None or not localized):
                    return m
            await asyncio.sleep(0.02)


def test_serial_lines_localize_the_robot_and_unplug_replug_recover_before_a_job(
    tmp_path: Path,
) -> None:
    async def scenario() -> None:
        async with serial_scene(tmp_path) as (world, rrc, cable, agent):
            # Localized at start from the cable (the RMC's lines are all garbage).
            first = await state_after(rrc, 0, "connected", localized=True)
            assert first.pose is not None and not first.pose.inferred
            assert (first.pose.floor, first.pose.landmark) == (2, 201)
            sim = world.robots["1A"]
            assert math.hypot(first.pose.x - sim.x, first.pose.y - sim.y) < 0.08

            cable.unplug()
            lost = await state_after(rrc, len(rrc.received), "disconnected")
            assert lost.status == "error"  # so the RRC sends its jobs elsewhere
            refused = assign(rrc, "st2", "far2", job_id=1)
            await rrc.send(refused)
            reply = await rrc.reply_to(refused)
            assert isinstance(reply, p.ErrorReply) and reply.code == "busy"
            assert reply.message == f"its StarGazer on {cable.path} is disconnected"

            cable.plug()
            back = await state_after(rrc, len(rrc.received), "connected")
            assert back.status in ("idle", "charging")
            serial = agent.serial_stargazer
            assert serial is not None and serial.disconnects == 1
            lines_before_job = serial.lines

            # The same agent drives a whole job on the re-plugged sensor.
            await rrc.send(assign(rrc, "st2", "far2", job_id=2))
            done = await rrc.wait_for(ended(2), timeout=90)
            assert done.kind == "finished", (done, events(rrc, 2)[-3:])
            await home_and_charging(world)
            assert serial.lines > lines_before_job
            assert serial.garbage_lines > 0  # the noise was seen, counted and dropped
            assert agent.nav is not None and agent.nav.stats.garbage_lines == 0
            home = agent.nav.pose
            assert home is not None and math.hypot(home.x - sim.x, home.y - sim.y) < 0.08

    asyncio.run(scenario())
