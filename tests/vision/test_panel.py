"""Panel buttons (3.4.2) on rendered frames with known truth."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from robot_agent.sim.panel_render import render_panel_frame
from robot_agent.vision.labels import normalise_label
from robot_agent.vision.panel import (
    ButtonCircle,
    LabelCandidate,
    PanelReader,
    second_read_candidates,
    stretch_contrast,
    suppress_overlapping,
)

FLOORS = ["B1", "G", "1", "2", "3", "4", "5", "6"]


def _inside(center: tuple[float, float], bbox: tuple[int, int, int, int]) -> bool:
    x, y, w, h = bbox
    return x <= center[0] <= x + w and y <= center[1] <= y + h


@pytest.mark.parametrize("mirrored", [False, True])
def test_every_floor_is_found_on_a_rendered_panel(
    panel_reader: PanelReader, mirrored: bool
) -> None:
    image, depth, truth = render_panel_frame(11, FLOORS, mirrored=mirrored, lighting="normal")
    for floor in FLOORS:
        match = panel_reader.find_floor_button(image, floor, mirrored=mirrored, depth=depth)
        assert match is not None, floor
        assert _inside(match.center_px, truth.button(floor).bbox), floor
        assert match.xyz_camera_m is not None
        assert np.linalg.norm(np.subtract(match.xyz_camera_m, truth.button(floor).xyz_m)) < 0.01


def test_mirrored_frame_read_as_unmirrored_misses_or_never_returns_a_wrong_button(
    panel_reader: PanelReader,
) -> None:
    image, _, truth = render_panel_frame(12, FLOORS, mirrored=True, lighting="normal")
    match = panel_reader.find_floor_button(image, "B1", mirrored=False, layout="left")
    # Read without the flip, "B1" is mirrored text: it must not be mistaken for B1's button.
    assert match is None or _inside(match.center_px, truth.button("B1").bbox)


def test_labels_on_the_buttons(panel_reader: PanelReader) -> None:
    image, _, truth = render_panel_frame(
        13, ["1", "2", "3", "4"], label_position="on", distance_m=0.45, lighting="normal"
    )
    for floor in ["1", "2", "3", "4"]:
        match = panel_reader.find_floor_button(image, floor, layout="on")
        assert match is not None and _inside(match.center_px, truth.button(floor).bbox), floor


def test_a_floor_the_panel_does_not_have_is_not_found(panel_reader: PanelReader) -> None:
    image, _, _ = render_panel_frame(14, ["1", "2", "3"], lighting="normal")
    assert panel_reader.find_floor_button(image, "7") is None


def test_ground_floor_alias(panel_reader: PanelReader) -> None:
    image, _, truth = render_panel_frame(15, ["0", "1", "2"], lighting="normal")
    match = panel_reader.find_floor_button(image, "G")
    assert match is not None and _inside(match.center_px, truth.button("0").bbox)


def test_contrast_stretch_clips_dark_pixels_to_black_not_bright() -> None:
    gray = np.full((100, 100), 128, np.uint8)
    gray[:, :50] = 200
    gray[0, :5] = 0  # a few pixels below the 1st percentile
    stretched = stretch_contrast(gray)
    assert stretched[0, 0] == 0 and stretched[50, 75] == 0 and stretched[50, 25] == 255


def test_mirrored_stream_labels_are_flipped_before_ocr(panel_reader: PanelReader) -> None:
    image, _, _ = render_panel_frame(16, ["1", "2", "3"], mirrored=True, lighting="normal")
    reads = panel_reader.read_labels(image, mirrored=True, layout="left")
    assert {normalise_label(r.text) for _, r in reads} >= {"1", "2", "3"}


def test_of_overlapping_circles_the_one_on_the_button_ring_is_kept() -> None:
    gray = np.full((200, 300), 170, np.uint8)
    for x in (60, 150, 240):
        cv2.circle(gray, (x, 100), 20, 60, 4)  # three button rings
    ring, beside, through_plate = (150.0, 100.0, 20.0), (175.0, 104.0, 27.0), (60.0, 160.0, 15.0)
    kept = suppress_overlapping(gray, [beside, ring, (60.0, 100.0, 20.0), through_plate])
    assert ring in kept and beside not in kept and through_plate not in kept


def test_second_read_tries_the_other_polarity() -> None:
    button = ButtonCircle(50.0, 50.0, 10.0)
    first = LabelCandidate((10, 40, 12, 16), True, button, "left")
    (second,) = second_read_candidates([first])
    assert second.bright_text is False and second.bbox == first.bbox
