"""Look again: a second frame from closer or aside before the paper's retries (issue 18)."""

from __future__ import annotations

import asyncio
import io

import cv2
import numpy as np
import pytest

from maps.model import Elevator, PanelProfile
from robot_agent.sim.panel_render import Lighting, render_panel_frame
from robot_agent.vision.look_again import (
    LOOKS,
    Frame,
    Look,
    press_floor_button,
    read_panel_with_retries,
)
from robot_agent.vision.panel import PanelReader
from robot_agent.vision.panel_profile import ReadingProfile

FLOORS = ["-1", "0", "1", "2"]
XYZ = tuple[float, float, float]


def occluded(bgr: np.ndarray) -> np.ndarray:
    """The frame with a dark shape over the panel (a passenger in front of the camera)."""
    out = bgr.copy()
    out[:, 120:560] = 35
    return out


def test_an_unreadable_first_frame_is_answered_by_the_second_look(
    panel_reader: PanelReader,
) -> None:
    bgr, depth, truth = render_panel_frame(11, FLOORS, mirrored=True, lighting=Lighting())
    taken: list[Look] = []

    async def capture(look: Look) -> Frame:
        taken.append(look)
        return Frame(occluded(bgr) if len(taken) == 1 else bgr, depth, mirrored=True)

    profile = ReadingProfile(tuple(FLOORS), "left")
    result = asyncio.run(read_panel_with_retries(capture, "-1", profile, panel_reader))
    assert taken == list(LOOKS[:2]) and taken[1].forward_m > 0  # closer, then found
    assert not result.looks[0][1].found and result.looks[0][1].reason
    assert result.answer.found
    x, y, w, h = truth.button("-1").bbox
    u, v = result.answer.match.center_px
    assert x <= u <= x + w and y <= v <= y + h
    assert result.answer.match.xyz_arm_m is not None


def test_every_look_is_taken_before_giving_up(panel_reader: PanelReader) -> None:
    blank = np.full((480, 640, 3), 128, np.uint8)
    taken: list[Look] = []

    async def capture(look: Look) -> Frame | None:
        taken.append(look)
        return None if len(taken) == 2 else Frame(blank)

    result = asyncio.run(read_panel_with_retries(capture, "2", None, panel_reader))
    assert taken == list(LOOKS) and not result.answer.found
    assert [a.reason for _, a in result.looks][1] == "no frame"


def test_a_floor_not_on_the_panel_takes_no_look(panel_reader: PanelReader) -> None:
    async def capture(look: Look) -> Frame:
        raise AssertionError("no frame should be taken")

    profile = ReadingProfile(tuple(FLOORS))
    result = asyncio.run(read_panel_with_retries(capture, "7", profile, panel_reader))
    assert not result.answer.found and "not on this panel" in result.answer.reason


class PanelRobot:
    """The camera, arm and moves press_floor_button uses: each frame taken is the next of
    `frames` (BGR, depth), or the last one again; presses and moves are recorded."""

    def __init__(self, frames: list[tuple[np.ndarray, np.ndarray]]) -> None:
        self.frames = frames
        self.taken = 0
        self.presses: list[XYZ] = []
        self.moves: list[float] = []
        self.turns: list[float] = []

    async def camera(self, name: str) -> tuple[bytes, bytes]:
        image, depth = self.frames[min(self.taken, len(self.frames) - 1)]
        self.taken += 1
        buffer = io.BytesIO()
        np.save(buffer, depth)
        return cv2.imencode(".png", image)[1].tobytes(), buffer.getvalue()

    async def arm_press(self, x: float, y: float, z: float) -> None:
        self.presses.append((x, y, z))

    async def move(self, metres: float) -> None:
        self.moves.append(metres)

    async def rotate(self, degrees: float) -> None:
        self.turns.append(degrees)


def two_floor_elevator() -> Elevator:
    from tests.sim.conftest import small_building

    elevator = small_building().elevators[0]
    elevator.panel = PanelProfile(labels={2: "2", 3: "3"}, label_side="left")
    return elevator


def test_the_closer_look_stops_where_the_depth_camera_still_reads_the_panel() -> None:
    # The first frame (occluded) shows the panel 0.55 m away; with the depth camera's 0.5 m
    # minimum the 10 cm closer look is cut to 0.55 - 0.5 - 0.02 = 0.03 m, so the button it
    # then finds can be pressed from there.
    bgr, depth, _ = render_panel_frame(11, ["2", "3"], mirrored=True, distance_m=0.53)
    robot = PanelRobot([(occluded(bgr), np.full_like(depth, 0.55)), (bgr, depth)])
    assert asyncio.run(press_floor_button(robot, robot, two_floor_elevator(), 3, min_depth_m=0.5))
    assert robot.moves == [pytest.approx(0.03)] and not robot.turns
    assert robot.taken == 2 and len(robot.presses) == 1


def test_a_button_found_too_near_is_read_again_after_backing_off_and_pressed_from_there() -> None:
    # The panel's middle reads 0.55 m, so the closer look is cut to 3 cm, yet the button
    # found there is (by the caller's arm geometry) too near: the caller backs off and the
    # button is read again from there; only that second reading's XYZ is pressed.
    bgr, depth, _ = render_panel_frame(11, ["2", "3"], mirrored=True, distance_m=0.53)
    far_bgr, far_depth, _ = render_panel_frame(11, ["2", "3"], mirrored=True, distance_m=0.6)
    robot = PanelRobot(
        [(occluded(bgr), np.full_like(depth, 0.55)), (bgr, depth), (far_bgr, far_depth)]
    )
    asked: list[XYZ] = []

    async def backed_off(xyz: XYZ) -> bool:
        asked.append(xyz)
        return len(asked) == 1  # the first XYZ is too near; the one after backing off is not

    assert asyncio.run(
        press_floor_button(
            robot, robot, two_floor_elevator(), 3, backed_off=backed_off, min_depth_m=0.5
        )
    )
    assert robot.taken == 3  # the button was read a third time, after backing off
    assert len(asked) == 2 and robot.presses == [asked[1]]
    assert asked[1][0] > asked[0][0]  # farther ahead in the arm frame: seen from farther


def test_a_button_still_too_near_after_every_back_off_is_not_pressed() -> None:
    bgr, depth, _ = render_panel_frame(11, ["2", "3"], mirrored=True, distance_m=0.53)
    robot = PanelRobot([(bgr, depth)])

    async def always_near(xyz: XYZ) -> bool:
        return True

    pressed = asyncio.run(
        press_floor_button(robot, robot, two_floor_elevator(), 3, backed_off=always_near)
    )
    assert not pressed and not robot.presses
    assert robot.taken == 3  # the first reading and one after each of the 2 back-offs
