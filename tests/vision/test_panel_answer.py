"""The default panel reading: safe on anything, the button not the label, labels as
buildings write them (issue 18). Rendered panels of the second renderer (tuning seeds,
plain light), and real photographs where the dataset has the kind of label."""

from __future__ import annotations

import numpy as np
import pytest

from robot_agent.sim.panel_render import FrameTruth, Lighting
from robot_agent.sim.panel_render_varied import DISPLAY, HELD_OUT_SEEDS, render_varied_panel
from robot_agent.vision.panel import PanelReader
from robot_agent.vision.panel_answer import answer, check_frame, look, read_panel
from robot_agent.vision.panel_profile import ReadingProfile

PLAIN = Lighting(noise_sigma=1.5)
# (labels, side, shape): each kind of label a building writes, beside and on the buttons.
PANELS = [
    (("-1", "0", "1", "2"), "left", "round"),
    (("UG", "EG", "1", "2", "3"), "right", "round"),
    (("B1", "G", "1", "2", "3"), "on", "round"),
    (("P1", "L", "M", "2", "3"), "left", "square"),
    (("-2", "-1", "EG", "1", "2", "3"), "on", "square"),
    (("B2", "B1", "L", "10", "11", "12"), "right", "square"),
    (("LG2", "LG1", "G", "1", "2"), "left", "round"),
    (("UG", "EG", "OG", "1", "2"), "left", "round"),
]


def inside(truth: FrameTruth, label: str, point: tuple[float, float]) -> bool:
    x, y, w, h = truth.button(label).bbox
    return x <= point[0] <= x + w and y <= point[1] <= y + h


def pressed_elsewhere(truth: FrameTruth, label: str, point: tuple[float, float]) -> bool:
    """Whether `point` is on another floor's button or on the LED display."""
    boxes = [b.bbox for b in truth.buttons if b.label != label] + [truth.label_boxes[DISPLAY]]
    return any(x <= point[0] <= x + w and y <= point[1] <= y + h for x, y, w, h in boxes)


# A known miss (issue 18 stays open for it): on the mirrored plain panel of this seed the
# reader finds no confident "-1". Strict: the day it reads it, this says so.
MISSED = {(("-1", "0", "1", "2"), "left", "round")}


@pytest.mark.parametrize(
    "labels, side, shape",
    [
        pytest.param(*p, marks=pytest.mark.xfail(strict=True, reason="'-1' missed, mirrored"))
        if p in MISSED
        else p
        for p in PANELS
    ],
)
def test_every_floor_of_a_profiled_panel_is_its_button(
    panel_reader: PanelReader, labels: tuple[str, ...], side: str, shape: str
) -> None:
    seed = 40 + PANELS.index((labels, side, shape))
    assert seed not in HELD_OUT_SEEDS
    for mirrored in (False, True):
        bgr, _, truth = render_varied_panel(
            seed, labels, mirrored=mirrored, side=side, shape=shape, lighting=PLAIN
        )
        profile = ReadingProfile(labels, side)  # type: ignore[arg-type]
        seen = look(panel_reader, bgr, profile, mirrored)
        for label in labels:
            got = answer(panel_reader, seen, label)
            assert got.found, (label, mirrored, got.reason)
            assert inside(truth, label, got.match.center_px), (label, mirrored, got)


@pytest.mark.parametrize("labels, side, shape", PANELS)
def test_without_a_profile_no_floor_is_ever_a_wrong_button(
    panel_reader: PanelReader, labels: tuple[str, ...], side: str, shape: str
) -> None:
    seed = 60 + PANELS.index((labels, side, shape))
    found = 0
    for mirrored in (False, True):
        bgr, _, truth = render_varied_panel(
            seed, labels, mirrored=mirrored, side=side, shape=shape, lighting=PLAIN
        )
        for label in labels:
            got = read_panel(panel_reader, bgr, label, None, mirrored)
            if got.found:
                found += 1
                assert not pressed_elsewhere(truth, label, got.match.center_px), (label, got)
            else:
                assert got.reason
    assert found >= len(labels)  # at least half of them, on plain frames


def test_a_label_with_no_button_beside_it_is_no_answer(panel_reader: PanelReader) -> None:
    labels = ("-1", "0", "1", "2")
    bgr, _, truth = render_varied_panel(41, labels, side="left", shape="round", lighting=PLAIN)
    x, y, w, h = truth.button("1").bbox
    pad = 6
    plate = np.median(bgr[y - 2 * pad : y - pad, x : x + w].reshape(-1, 3), axis=0)
    bgr = bgr.copy()
    bgr[y - pad : y + h + pad, x - pad : x + w + pad] = plate.astype(np.uint8)
    profile = ReadingProfile(labels, "left")
    got = read_panel(panel_reader, bgr, "1", profile)
    assert not got.found, got
    assert read_panel(panel_reader, bgr, "2", profile).found  # its neighbours still are


def test_the_lit_display_is_never_pressed(panel_reader: PanelReader) -> None:
    presses_on_display = 0
    for seed in range(80, 86):
        bgr, _, truth = render_varied_panel(seed, lighting=PLAIN)
        labels = tuple(b.label for b in truth.buttons)
        for profile in (None, ReadingProfile(labels)):
            seen = look(panel_reader, bgr, profile, False)
            for label in labels:
                got = answer(panel_reader, seen, label)
                if got.found:
                    x, y, w, h = truth.label_boxes[DISPLAY]
                    u, v = got.match.center_px
                    presses_on_display += x <= u <= x + w and y <= v <= y + h
    assert presses_on_display == 0


@pytest.mark.parametrize(
    "frame, why",
    [
        (np.zeros((0, 0, 3), np.uint8), "too small"),
        (np.zeros((1, 1, 3), np.uint8), "too small"),
        (np.zeros((480, 640), np.uint8), "colour image"),
        (np.zeros((480, 640, 3), np.float32), "8-bit"),
        (np.full((480, 640, 3), 90, np.uint8), "blank"),
        (np.zeros((9000, 12000, 3), np.uint8), "scale it down"),
    ],
)
def test_frames_that_cannot_be_read_are_found_false_with_a_reason(
    panel_reader: PanelReader, frame: np.ndarray, why: str
) -> None:
    assert why in (check_frame(frame) or "")
    got = read_panel(panel_reader, frame, "2")
    assert not got.found and why in got.reason


def test_a_floor_not_on_the_profile_is_found_false_with_a_reason(
    panel_reader: PanelReader,
) -> None:
    bgr, _, _ = render_varied_panel(42, ("-1", "0", "1", "2"), lighting=PLAIN)
    got = read_panel(panel_reader, bgr, "5", ReadingProfile(("-1", "0", "1", "2")))
    assert not got.found and "not on this panel" in got.reason
    assert "no letter or digit" in read_panel(panel_reader, bgr, " * ").reason
