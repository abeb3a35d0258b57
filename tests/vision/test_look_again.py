"""Look again: a second frame from closer or aside before the paper's retries (issue 18)."""

from __future__ import annotations

import asyncio
import io

import numpy as np
import pytest

from maps.model import PanelProfile
from robot_agent.sim.panel_render import Lighting, render_panel_frame
from robot_agent.vision.look_again import LOOKS, Frame, Look, read_panel_with_retries
from robot_agent.vision.panel import PanelReader
from robot_agent.vision.panel_profile import ReadingProfile

FLOORS = ["-1", "0", "1", "2"]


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


def test_the_closer_look_stops_where_the_depth_camera_still_reads_the_panel() -> None:
    # The first frame (occluded) shows the panel 0.55 m away; with the depth camera's 0.5 m
    # minimum the 10 cm closer look is cut to 0.55 - 0.5 - 0.02 = 0.03 m, so the button it
    # then finds can be pressed from there.
    import cv2

    from robot_agent.vision.look_again import press_floor_button
    from tests.sim.conftest import small_building

    bgr, depth, _ = render_panel_frame(11, ["2", "3"], mirrored=True, distance_m=0.53)
    elevator = small_building().elevators[0]
    elevator.panel = PanelProfile(labels={2: "2", 3: "3"}, label_side="left")
    frames = [(occluded(bgr), np.full_like(depth, 0.55)), (bgr, depth)]
    moves: list[float] = []
    presses: list[tuple[float, float, float]] = []

    class Robot:
        async def camera(self, name: str) -> tuple[bytes, bytes]:
            image, frame_depth = frames.pop(0)
            buffer = io.BytesIO()
            np.save(buffer, frame_depth)
            return cv2.imencode(".png", image)[1].tobytes(), buffer.getvalue()

        async def arm_press(self, x: float, y: float, z: float) -> None:
            presses.append((x, y, z))

        async def move(self, metres: float) -> None:
            moves.append(metres)

        async def rotate(self, degrees: float) -> None:
            raise AssertionError("no look aside is needed")

    robot = Robot()
    assert asyncio.run(press_floor_button(robot, robot, elevator, 3, min_depth_m=0.5))
    assert moves == [pytest.approx(0.03)]
    assert len(presses) == 1
