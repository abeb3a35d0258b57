"""Entry button (3.4.1) on rendered frames with known truth."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from robot_agent.sim.panel_render import LIGHTING_NAMES, render_entry_frame
from robot_agent.vision.entry import detect_entry_button
from robot_agent.vision.geometry import Intrinsics, median_depth, pixel_to_camera
from robot_agent.vision.settings import VisionSettings


def _inside(center: tuple[float, float], bbox: tuple[int, int, int, int]) -> bool:
    x, y, w, h = bbox
    return x <= center[0] <= x + w and y <= center[1] <= y + h


@pytest.mark.parametrize("lighting", LIGHTING_NAMES)
def test_entry_button_found_under_every_lighting_variant(lighting: str) -> None:
    for seed in range(3):
        image, _, truth = render_entry_frame(seed, 0.5, lighting=lighting)
        detection = detect_entry_button(image)
        assert detection is not None, (lighting, seed)
        assert _inside(detection.center_px, truth.buttons[0].bbox)


def test_no_detection_on_frames_without_the_landmark() -> None:
    for seed in range(30):
        image, _, _ = render_entry_frame(seed, 0.5, with_landmark=False)
        assert detect_entry_button(image) is None, seed


@pytest.mark.parametrize("distance_m", [0.45, 0.50, 0.55, 0.60])
def test_xyz_within_one_centimetre_at_paper_distances(distance_m: float) -> None:
    settings = VisionSettings()
    intrinsics = Intrinsics.from_settings(settings)
    for seed in range(5):
        image, depth, truth = render_entry_frame(100 + seed, distance_m)
        detection = detect_entry_button(image, settings=settings)
        assert detection is not None
        z = median_depth(depth, *detection.center_px, window_px=settings.depth_window_px)
        assert z is not None
        xyz = pixel_to_camera(*detection.center_px, z, intrinsics)
        assert np.linalg.norm(xyz - np.array(truth.buttons[0].xyz_m)) < 0.01


def test_rgb_baseline_loses_the_landmark_in_dim_light_where_hsl_keeps_it() -> None:
    image, _, _ = render_entry_frame(7, 0.5, lighting="dim")
    assert detect_entry_button(image, method="hsl") is not None
    assert detect_entry_button(image, method="rgb") is None


def test_rejects_a_grayscale_array() -> None:
    with pytest.raises(ValueError):
        detect_entry_button(np.zeros((480, 640), np.uint8))


def test_strong_highlights_do_not_hide_the_landmark() -> None:
    # A highlight's halo on a greenish wall is a round ring in the colour band.
    for seed in range(12):
        image, _, truth = render_entry_frame(seed, 0.5, lighting="specular")
        detection = detect_entry_button(image)
        assert detection is not None and _inside(detection.center_px, truth.buttons[0].bbox), seed


def _plate() -> np.ndarray:
    return np.full((480, 640, 3), (150, 150, 150), np.uint8)


def test_a_round_ring_in_the_landmark_colour_is_not_a_landmark() -> None:
    image = _plate()
    cv2.circle(image, (320, 240), 50, (40, 180, 40), 12)
    assert detect_entry_button(image) is None


def test_a_frame_cut_by_a_thin_streak_is_still_found() -> None:
    image = _plate()
    cv2.rectangle(image, (270, 190), (370, 290), (40, 180, 40), -1)
    image[205:275, 285:355] = 150
    image[:, 318:320] = 255  # a thin specular streak across the frame
    detection = detect_entry_button(image)
    assert detection is not None
    assert abs(detection.center_px[0] - 320) <= 2 and abs(detection.center_px[1] - 240) <= 2
