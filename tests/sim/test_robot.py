"""The simulated robot over real TCP: motion, StarGazer, sonar, batteries, arm, bad input."""

from __future__ import annotations

import asyncio
import math

import pytest

from maps.index import BuildingIndex
from robot_agent.localization import Localizer, normalize_angle
from robot_agent.rmc import RmcError
from robot_agent.sim.world import RobotSpec
from robot_agent.stargazer import DEAD_ZONE, StarGazerLineError, parse_line
from tests.sim.conftest import HOST, rmc_client, running_world, small_building


def run(coro):
    return asyncio.run(coro)


def test_move_and_rotate_change_the_true_pose_within_the_noise() -> None:
    async def scenario() -> None:
        async with running_world() as (_world, info), rmc_client(info) as rmc:
            start = await rmc.truth()
            assert (start.x, start.y, start.floor) == (0.0, 0.0, 2)
            assert await rmc.move(2.0, 0.5) == pytest.approx(2.0)
            after = await rmc.truth()
            assert after.x == pytest.approx(2.0, abs=0.06)  # ~1% scale error, 3 sigma
            assert after.y == pytest.approx(0.0, abs=0.03)
            assert abs(after.theta) < 2.0
            assert (after.x, after.y) != (2.0, 0.0)  # there is noise
            assert await rmc.rotate(90.0) == pytest.approx(90.0)
            turned = await rmc.truth()
            assert turned.theta == pytest.approx(after.theta + 90.0, abs=2.0)
            await rmc.move(-1.0, 0.5)
            back = await rmc.truth()
            assert back.y == pytest.approx(turned.y - 1.0, abs=0.05)

    run(scenario())


def test_readings_localize_to_the_truth_within_the_sensor_noise() -> None:
    building = small_building()
    localizer = Localizer(BuildingIndex(building))

    async def scenario() -> None:
        async with running_world(building=building) as (world, info), rmc_client(info) as rmc:
            for distance, turn in [
                (0.3, 40.0),
                (0.0, -40.0),
                (1.5, -120.0),
                (0.0, 120.0),
                (2.1, 175.0),
            ]:
                await rmc.move(distance, 0.8)
                await rmc.rotate(turn)
                await world.clock.sleep(0.2)  # a sample taken after the motion ended
                truth = await rmc.truth()
                readings = parse_line(await rmc.stargazer_line())
                assert len(readings) == 1
                pose = localizer.locate(readings[0])
                assert pose is not None and pose.floor == 2
                assert math.hypot(pose.x - truth.x, pose.y - truth.y) < 0.1  # 2 cm sigma
                assert abs(normalize_angle(pose.theta - truth.theta)) < 4.0  # 1 deg sigma

    run(scenario())


def test_dead_zone_between_landmarks_far_apart() -> None:
    async def scenario() -> None:
        async with running_world(speed=20.0) as (world, info), rmc_client(info) as rmc:
            await rmc.move(9.0, 1.0)  # landmarks at x=6 and x=12; the auto door opens on approach
            assert 7.6 < (await rmc.truth()).x < 10.4
            await world.clock.sleep(0.2)
            assert await rmc.stargazer_line() == DEAD_ZONE

    run(scenario())


def test_multi_id_firmware_reports_two_landmarks_in_view() -> None:
    async def scenario() -> None:
        async with running_world(multi_id=True) as (world, info), rmc_client(info) as rmc:
            await rmc.move(1.0, 0.5)  # halfway between 201 and 202
            await world.clock.sleep(0.2)
            readings = parse_line(await rmc.stargazer_line())
            assert sorted(r.landmark_id for r in readings) == [201, 202]

    run(scenario())


def test_garbage_and_misread_injection() -> None:
    async def scenario() -> None:
        async with running_world(garbage_rate=1.0) as (world, info), rmc_client(info) as rmc:
            for _ in range(5):
                with pytest.raises(StarGazerLineError):
                    parse_line(await rmc.stargazer_line())
                await world.clock.sleep(0.1)
        async with running_world(misread_rate=1.0) as (world, info), rmc_client(info) as rmc:
            for _ in range(5):
                (reading,) = parse_line(await rmc.stargazer_line())
                assert reading.landmark_id != 201
                await world.clock.sleep(0.1)

    run(scenario())


def test_stop_from_a_second_connection_ends_a_move_early() -> None:
    async def scenario() -> None:
        async with running_world(speed=20.0) as (_world, info), rmc_client(info) as rmc:
            moving = asyncio.create_task(rmc.move(5.0, 0.5))  # 10 world seconds
            await asyncio.sleep(0.1)  # 2 world seconds
            await rmc.stop()
            moved = await moving
            assert 0.1 < moved < 4.0
            assert (await rmc.truth()).x == pytest.approx(moved, abs=0.1)

    run(scenario())


def test_battery_drains_when_moving_and_charges_on_the_charger() -> None:
    async def scenario() -> None:
        robots = [RobotSpec("1A", battery=50.0)]
        async with running_world(robots, speed=200.0) as (world, info), rmc_client(info) as rmc:
            docked = await rmc.power()
            assert docked.charging
            await world.clock.sleep(120.0)  # two world minutes on the charger
            charged = await rmc.power()
            assert charged.main > docked.main + 1.5 and charged.aux > docked.aux + 1.5
            await rmc.move(4.0, 1.0)
            away = await rmc.power()
            assert not away.charging and away.main < charged.main
            await world.clock.sleep(60.0)
            assert (await rmc.power()).aux < away.aux
            # Drive back as an agent would: aim at the charger from the true pose.
            for _ in range(4):
                t = await rmc.truth()
                if math.hypot(t.x, t.y) < 0.02:
                    break
                bearing = math.degrees(math.atan2(-t.y, -t.x))
                await rmc.rotate(normalize_angle(bearing - t.theta))
                await rmc.move(math.hypot(t.x, t.y), 0.3)
            assert (await rmc.power()).charging

    run(scenario())


def test_sonar_sees_the_closed_elevator_door_and_the_cabin_when_open() -> None:
    robots = [RobotSpec("1A", start=(2, "e2"), heading=90.0)]

    async def scenario() -> None:
        async with running_world(robots) as (world, info), rmc_client(info) as rmc:
            assert 0.3 < await rmc.sonar() < 0.6
            world.elevators["E1"].request(2)
            while world.elevators["E1"].door != "open":
                await world.clock.sleep(0.1)
            assert await rmc.sonar() > 2.0
            await rmc.rotate(-90.0)
            assert await rmc.sonar() == pytest.approx(4.0)  # nothing in range

    run(scenario())


def test_grasp_and_place_only_at_a_station() -> None:
    async def scenario() -> None:
        async with running_world() as (_world, info), rmc_client(info) as rmc:
            with pytest.raises(RmcError) as error:
                await rmc.grasp()
            assert error.value.code == "arm_failure"
            await rmc.move(4.0, 0.5)
            await rmc.grasp()
            with pytest.raises(RmcError):
                await rmc.grasp()  # already holding
            await rmc.place()
        async with running_world(fail_arm=1.0) as (_world, info), rmc_client(info) as rmc:
            await rmc.move(4.0, 0.5)
            with pytest.raises(RmcError) as error:
                await rmc.grasp()
            assert error.value.code == "arm_failure"

    run(scenario())


def test_malformed_requests_get_errors_and_the_server_keeps_working() -> None:
    async def scenario() -> None:
        async with running_world() as (_world, info):
            reader, writer = await asyncio.open_connection(HOST, info["robots"]["1A"]["port"])
            bad = [
                b"MOVE abc 1\n",
                b"MOVE 1 -1\n",
                b"MOVE 1\n",
                b"FLY 3\n",
                b"\n",
                b"ARM PUSH 1 2 3\n",
                b"ROTATE nan\n",
                b"CAMERA sideways\n",
                b"\xff\xfe\n",
                b"X" * 10_000 + b"\n",
            ]
            for request in bad:
                writer.write(request)
                await writer.drain()
                reply = await reader.readline()
                assert reply.startswith(b"ERR bad_request"), (request[:20], reply)
            writer.write(b"PING\n")
            await writer.drain()
            assert await reader.readline() == b"OK PONG\n"
            writer.close()
            async with rmc_client(info) as rmc:
                await rmc.ping()

    run(scenario())
