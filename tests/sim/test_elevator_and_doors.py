"""Elevator car, doors, buttons and controllers of the simulator over real TCP."""

from __future__ import annotations

import asyncio

import pytest

from robot_agent.rmc import DoorControllerClient, RmcError
from robot_agent.sim.world import RobotSpec
from robot_agent.stargazer import parse_line
from tests.sim.conftest import HOST, aec_client, rmc_client, running_world, small_building

AT_ENTRY = [RobotSpec("1A", start=(2, "e2"), heading=90.0)]


def run(coro):
    return asyncio.run(coro)


async def wait_for_door(world, state: str, floor: int | None = None) -> float:
    """World time at which the car's door reaches `state` (on `floor`, if given)."""
    elevator = world.elevators["E1"]
    while elevator.door != state or (floor is not None and elevator.car_floor != floor):
        await world.clock.sleep(0.05)
    return world.clock.now()


async def press(world, rmc, button) -> None:
    truth = await rmc.truth()
    await rmc.arm_press(*button.in_arm_frame(truth.x, truth.y, truth.theta))


def test_ride_press_enter_ride_and_leave_with_the_expected_timing() -> None:
    async def scenario() -> None:
        async with running_world(AT_ENTRY, speed=20.0) as (world, info):
            elevator = world.elevators["E1"]
            async with rmc_client(info) as rmc, aec_client(info) as aec:
                with pytest.raises(RmcError) as blocked:
                    await rmc.move(1.5, 0.5)  # the door is closed
                assert blocked.value.code == "blocked"
                assert 0.4 < float(blocked.value.message.split()[0]) < 0.5
                await rmc.move(-float(blocked.value.message.split()[0]), 0.5)
                await press(world, rmc, elevator.shafts[2].hall_button)
                await wait_for_door(world, "open")
                assert (await aec.status()).door == "open"
                await rmc.move(1.5, 0.5)
                assert (await aec.occupants()).inside == ("1A",)
                await world.clock.sleep(0.2)
                (reading,) = parse_line(await rmc.stargazer_line())
                assert reading.landmark_id == 900 and reading.z == pytest.approx(1.3)
                truth = await rmc.truth()
                order = elevator.floors.index(3)
                await rmc.arm_press(
                    *elevator.shaft.panel_button(order).in_arm_frame(truth.x, truth.y, truth.theta)
                )
                while not elevator.moving:
                    await world.clock.sleep(0.05)
                departed = world.clock.now()
                assert (await aec.status()).moving
                arrived = await wait_for_door(world, "opening", floor=3)
                # 4 s per floor from the map (poll resolution 0.05 world s, scheduling slack)
                assert 3.8 < arrived - departed < 5.0
                ride = await rmc.truth()
                assert ride.floor == 3
                assert ride.x == pytest.approx(truth.x + 100.0, abs=1e-6)  # floor 3 reference
                await wait_for_door(world, "open", floor=3)
                await rmc.move(-1.5, 0.5)
                left = await rmc.truth()
                assert left.floor == 3 and left.y < 2.3
                occupants = await aec.occupants()
                assert occupants.inside == () and occupants.max_ever == 1

    run(scenario())


def test_two_robots_in_the_car_are_counted() -> None:
    robots = [
        RobotSpec("1A", start=(2, "e2"), heading=90.0),
        RobotSpec("2B", start=(2, "k2b"), heading=90.0),
    ]

    async def scenario() -> None:
        async with running_world(robots) as (world, info), aec_client(info) as aec:
            await aec.hold(30.0)
            await wait_for_door(world, "open")
            async with rmc_client(info, "1A") as a, rmc_client(info, "2B") as b:
                await a.move(1.7, 0.5)
                await b.move(3.0, 0.5)
                assert (await aec.occupants()).max_ever == 2

    run(scenario())


def test_press_miss_injection_makes_the_press_fail_and_the_door_stays_closed() -> None:
    async def scenario() -> None:
        async with (
            running_world(AT_ENTRY, fail_press=1.0) as (world, info),
            rmc_client(info) as rmc,
        ):
            button = world.elevators["E1"].shafts[2].hall_button
            with pytest.raises(RmcError) as error:
                await press(world, rmc, button)
            assert error.value.code == "arm_failure"
            await world.clock.sleep(5.0)
            assert world.elevators["E1"].door == "closed"
        async with running_world(AT_ENTRY) as (world, info), rmc_client(info) as rmc:
            truth = await rmc.truth()
            x, y, z = (
                world.elevators["E1"]
                .shafts[2]
                .hall_button.in_arm_frame(truth.x, truth.y, truth.theta)
            )
            with pytest.raises(RmcError) as error:
                await rmc.arm_press(x, y + 0.03, z)  # 3 cm beside the button
            assert error.value.code == "arm_failure"
            with pytest.raises(RmcError):
                await rmc.arm_press(2.0, 0.0, 1.0)  # out of reach

    run(scenario())


def test_stuck_door_stays_closed_and_the_controller_can_still_be_asked() -> None:
    async def scenario() -> None:
        async with (
            running_world(AT_ENTRY, door_stuck=1.0) as (world, info),
            aec_client(info) as aec,
        ):
            await aec.call(2)
            await world.clock.sleep(5.0)
            status = await aec.status()
            assert (status.floor, status.door, status.moving) == (2, "closed", False)
            assert world.elevators["E1"].stuck_count >= 1

    run(scenario())


def test_aec_call_moves_the_car_and_bad_floors_are_refused() -> None:
    async def scenario() -> None:
        async with running_world(AT_ENTRY) as (world, info), aec_client(info) as aec:
            await aec.call(3)
            await wait_for_door(world, "open", floor=3)
            with pytest.raises(RmcError) as error:
                await aec.goto(7)
            assert error.value.code == "bad_floor"

    run(scenario())


def test_aec_offline_replies_err_offline() -> None:
    async def scenario() -> None:
        async with running_world(AT_ENTRY, controller_offline=True) as (_world, info):
            assert info["elevators"]["E1"]["offline"] is True
            async with aec_client(info) as aec:
                for request in (aec.call(2), aec.status(), aec.hold(5.0)):
                    with pytest.raises(RmcError) as error:
                        await request
                    assert error.value.code == "offline"

    run(scenario())


def test_controlled_door_blocks_a_move_until_opened() -> None:
    async def scenario() -> None:
        robots = [RobotSpec("1A", start=(2, "k2b"), heading=0.0)]
        async with running_world(robots, building=small_building(door_controller=True)) as (
            world,
            info,
        ):
            assert info["doors"]["D2"]["mode"] == "controller"
            door = DoorControllerClient()
            await door.connect(HOST, info["doors"]["D2"]["port"])
            async with rmc_client(info) as rmc:
                with pytest.raises(RmcError) as blocked:
                    await rmc.move(4.0, 0.5)
                assert blocked.value.code == "blocked"
                moved = float(blocked.value.message.split()[0])
                assert moved == pytest.approx(1.75, abs=0.05)  # door at x=8, robot radius 0.25
                assert await rmc.sonar() < 0.05
                assert await door.status() == "closed"
                await door.open()
                while await door.status() != "open":
                    await world.clock.sleep(0.1)
                await rmc.move(4.0 - moved, 0.5)
                assert (await rmc.truth()).x == pytest.approx(10.0, abs=0.1)
            await door.close()

    run(scenario())


def test_camera_sends_png_and_depth_frames() -> None:
    import io

    import numpy as np

    async def scenario() -> None:
        async with running_world(AT_ENTRY) as (_world, info), rmc_client(info) as rmc:
            png, npy = await rmc.camera("entry")
            assert png.startswith(b"\x89PNG")
            depth = np.load(io.BytesIO(npy))
            assert depth.dtype == np.float32 and depth.ndim == 2
            with pytest.raises(RmcError) as error:
                await rmc.camera("panel")  # not in a cabin
            assert error.value.code == "unavailable"
            await rmc.ping()  # the connection is still in step

    run(scenario())
