"""The simulated arm camera is faithful: vision on its frames finds buttons where they are.

Over real TCP on the sample building (CELISCA, elevator E1): `CAMERA entry|panel` ->
`vision.buttons` -> `ARM PRESS`, the way the agent's elevator handler presses.
"""

from __future__ import annotations

import asyncio
import io
import math

import numpy as np
import pytest

from maps.index import BuildingIndex
from maps.io import load_building
from robot_agent.rmc import RmcClient, RmcError
from robot_agent.sim import camera as sim_camera
from robot_agent.sim import panel_render as render
from robot_agent.sim.layout import Shaft, panel_button_offset, shafts_of
from robot_agent.sim.world import RobotSpec, World
from robot_agent.vision import buttons
from robot_agent.vision.geometry import camera_to_arm
from robot_agent.vision.settings import DEFAULT_CAMERA_TO_ARM
from tests.sim.conftest import rmc_client, running_world

CELISCA = load_building("maps/buildings/celisca.yaml")
FRAMES_PER_PRESS = 3  # the agent's elevator handler tries three times too
TOLERANCE_M = 0.01


def run(coro):
    return asyncio.run(coro)


def at_entry(floor: int = 2) -> list[RobotSpec]:
    """The robot on E1's entry point of `floor`, facing the door."""
    elevator = CELISCA.elevators[0]
    return [RobotSpec("1A", start=(floor, elevator.entries[floor]), heading=0.0)]


def shift_left(world: World, metres: float) -> None:
    """Put the robot `metres` to the left of where it stands (a pose error it does not know)."""
    robot = world.robots["1A"]
    a = math.radians(robot.theta)
    robot.x -= metres * math.sin(a)
    robot.y += metres * math.cos(a)
    robot.record(world.clock.now())


async def frame(rmc: RmcClient, name: str) -> tuple[np.ndarray, np.ndarray]:
    import cv2

    png, npy = await rmc.camera(name)
    bgr = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    return bgr, np.load(io.BytesIO(npy), allow_pickle=False)


async def locate_entry_button(rmc: RmcClient) -> np.ndarray:
    for _ in range(FRAMES_PER_PRESS):
        found = buttons.entry_button_xyz(*await frame(rmc, "entry"))
        if found is not None:
            return found
    raise AssertionError("no entry button in the camera frames")


async def locate_floor_button(rmc: RmcClient, label: str) -> np.ndarray:
    for _ in range(FRAMES_PER_PRESS):
        found = buttons.floor_button_xyz(*await frame(rmc, "panel"), label)
        if found is not None:
            return found
    raise AssertionError(f"no floor button {label!r} in the camera frames")


async def true_arm_xyz(world: World, rmc: RmcClient, button) -> np.ndarray:
    truth = await rmc.truth()
    return np.array(button.in_arm_frame(truth.x, truth.y, truth.theta))


async def wait_until(world: World, condition, timeout_world_s: float = 60.0) -> None:
    started = world.clock.now()
    while not condition():
        assert world.clock.now() - started < timeout_world_s, "timed out (world time)"
        await world.clock.sleep(0.05)


@pytest.mark.parametrize("lateral_error_m", [0.0, 0.05, -0.05])
def test_entry_camera_press_registers_the_hall_call(lateral_error_m: float) -> None:
    async def scenario() -> None:
        async with running_world(at_entry(2), building=CELISCA) as (world, info):
            elevator = world.elevators["E1"]
            shift_left(world, lateral_error_m)
            async with rmc_client(info) as rmc:
                seen = await locate_entry_button(rmc)
                true = await true_arm_xyz(world, rmc, elevator.shafts[2].hall_button)
                # The camera sees where the button really is, whatever the pose error.
                assert np.linalg.norm(seen - true) < TOLERANCE_M
                await rmc.arm_press(*seen)
                await wait_until(world, lambda: elevator.car_floor == 2 and elevator.door == "open")

    run(scenario())


def test_entry_press_calls_the_car_from_another_floor() -> None:
    async def scenario() -> None:
        async with running_world(at_entry(3), building=CELISCA) as (world, info):
            elevator = world.elevators["E1"]
            assert elevator.car_floor == 2
            async with rmc_client(info) as rmc:
                await rmc.arm_press(*await locate_entry_button(rmc))
                await wait_until(world, lambda: elevator.car_floor == 3 and elevator.door == "open")

    run(scenario())


def test_panel_camera_press_sends_the_car_to_the_labelled_floor() -> None:
    async def scenario() -> None:
        elevator_map = CELISCA.elevators[0]
        cabin = [RobotSpec("1A", start=(2, elevator_map.cabins[2]), heading=0.0)]
        async with running_world(cabin, building=CELISCA) as (world, info):
            elevator = world.elevators["E1"]
            assert world.cabin_of(world.robots["1A"]) is elevator
            label = elevator_map.button_labels[3]
            async with rmc_client(info) as rmc:
                seen = await locate_floor_button(rmc, label)
                order = elevator.floors.index(3)
                true = await true_arm_xyz(world, rmc, elevator.shaft.panel_button(order))
                assert np.linalg.norm(seen - true) < TOLERANCE_M
                await rmc.arm_press(*seen)
                await wait_until(world, lambda: elevator.car_floor == 3)
                assert world.robots["1A"].floor == 3  # it rode along

    run(scenario())


def test_injected_press_failures_still_miss_a_correctly_seen_button() -> None:
    async def scenario() -> None:
        async with running_world(at_entry(2), building=CELISCA, fail_press=1.0) as (world, info):
            elevator = world.elevators["E1"]
            async with rmc_client(info) as rmc:
                with pytest.raises(RmcError) as missed:
                    await rmc.arm_press(*await locate_entry_button(rmc))
                assert missed.value.code == "arm_failure" and "injected" in missed.value.message
                await world.clock.sleep(3.0)
                assert elevator.door == "closed" and not elevator.stops

    run(scenario())


def test_a_camera_facing_away_from_the_wall_sees_no_button() -> None:
    async def scenario() -> None:
        facing_away = [RobotSpec("1A", start=(2, "f2_lift"), heading=180.0)]
        async with (
            running_world(facing_away, building=CELISCA) as (_world, info),
            rmc_client(info) as rmc,
        ):
            bgr, depth = await frame(rmc, "entry")
            assert bgr.shape == (480, 640, 3) and not depth.any()
            assert buttons.entry_button_xyz(bgr, depth) is None

    run(scenario())


def test_frames_vary_per_request_and_repeat_per_seed() -> None:
    async def frames(seed: int) -> list[bytes]:
        async with (
            running_world(at_entry(2), building=CELISCA, seed=seed) as (_world, info),
            rmc_client(info) as rmc,
        ):
            return [(await rmc.camera("entry"))[0] for _ in range(2)]

    first, again = run(frames(3)), run(frames(3))
    assert first == again
    assert first[0] != first[1]


def _render_truth_in_arm_frame(
    shaft: Shaft, labels: list[str], robot: tuple[float, float, float]
) -> dict[str, np.ndarray]:
    """Where the renderer draws each panel button, mapped to the arm frame by the calibration."""
    pose = sim_camera.camera_from_wall(*robot, sim_camera.wall_to_world(*shaft.panel_wall()))
    _bgr, _depth, truth = render.render_panel_frame(
        1, labels, mirrored=True, lighting="normal", camera_from_wall=pose
    )
    transform = np.asarray(DEFAULT_CAMERA_TO_ARM)
    return {b.label: camera_to_arm(np.array(b.xyz_m), transform) for b in truth.buttons}


@pytest.mark.parametrize("count", [1, 2, 5, 6, 9])
def test_rendered_panel_buttons_are_where_the_simulator_presses_them(count: int) -> None:
    shaft = shafts_of(BuildingIndex(CELISCA), CELISCA.elevators[0])[2]
    shaft.panel_floors = count
    labels = [f"F{k}" for k in range(count)]
    robot = (shaft.cabin_x, shaft.cabin_y + 0.03, shaft.direction + 2.0)
    drawn = _render_truth_in_arm_frame(shaft, labels, robot)
    for order, label in enumerate(labels):
        pressed = np.array(shaft.panel_button(order).in_arm_frame(*robot))
        assert drawn[label] == pytest.approx(pressed, abs=1e-6)


def test_panel_layout_puts_the_lowest_floor_at_the_bottom_of_the_first_column() -> None:
    right0, down0 = panel_button_offset(0, 6)
    right2, down2 = panel_button_offset(2, 6)
    right3, _ = panel_button_offset(3, 6)
    assert right0 == right2 < right3  # three rows in two columns
    assert down0 > down2  # "down" grows downwards: floor 0 is lower
    with pytest.raises(ValueError):
        panel_button_offset(6, 6)
