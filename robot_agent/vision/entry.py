"""The elevator entry button, found by the coloured square landmark framed around it (3.4.1)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np

from robot_agent.vision.settings import VisionSettings, default_settings

Method = Literal["hsl", "rgb"]


@dataclass(frozen=True)
class Detection:
    """A found entry button: its landmark's pixel box, the button centre, and a 0..1 score."""

    center_px: tuple[float, float]
    bbox: tuple[int, int, int, int]  # x, y, w, h
    score: float
    method: Method


def landmark_mask(bgr: np.ndarray, method: Method, settings: VisionSettings) -> np.ndarray:
    """The binary (0/255) mask of pixels in the landmark's colour band. 3.4.1 (c)."""
    if method == "hsl":
        # OpenCV orders the channels H, L, S.
        hls = cv2.cvtColor(bgr, cv2.COLOR_BGR2HLS)
        low = np.array(
            [settings.hue_min, settings.lightness_min, settings.saturation_min], np.uint8
        )
        high = np.array([settings.hue_max, settings.lightness_max, 255], np.uint8)
        return cv2.inRange(hls, low, high)
    # The paper's first variant: fixed RGB thresholds, which drift with the light.
    b, g, r = cv2.split(bgr)
    bright = g >= settings.rgb_green_min
    leads_r = cv2.subtract(g, r) >= settings.rgb_margin
    leads_b = cv2.subtract(g, b) >= settings.rgb_margin
    return ((bright & leads_r & leads_b).astype(np.uint8)) * 255


def _colour_ok(hls_pixels: np.ndarray, settings: VisionSettings) -> bool:
    """3.4.1 (f) colour check: the component's median colour lies inside the band."""
    hue, light, sat = np.median(hls_pixels, axis=0)
    return bool(
        settings.hue_min <= hue <= settings.hue_max
        and settings.lightness_min <= light <= settings.lightness_max
        and sat >= settings.saturation_min
    )


def detect_entry_button(
    bgr: np.ndarray,
    method: Method = "hsl",
    settings: VisionSettings | None = None,
) -> Detection | None:
    """The entry button in a BGR frame, or None when no landmark passes every check.

    Steps (3.4.1 (c)-(f)): colour band mask (HLS by default, RGB as the paper's baseline),
    a small closing so a specular streak does not cut the frame, connected components,
    side length limits, squareness (aspect ratio), a frame-like fill ratio (a square ring
    is neither a line nor a filled blob), and a colour check of the component's pixels.
    When several pass, the most square one wins.
    """
    settings = settings or default_settings()
    if bgr.ndim != 3 or bgr.shape[2] != 3:
        raise ValueError(f"expected a BGR image (H, W, 3), got shape {bgr.shape}")
    mask = landmark_mask(bgr, method, settings)
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    hls = cv2.cvtColor(bgr, cv2.COLOR_BGR2HLS) if method == "hsl" else None
    best: Detection | None = None
    for index in range(1, count):
        x, y, w, h, area = (int(v) for v in stats[index])
        if not (
            settings.landmark_side_min_px <= min(w, h)
            and max(w, h) <= settings.landmark_side_max_px
        ):
            continue
        aspect_error = abs(w / h - 1.0)
        if aspect_error > settings.landmark_aspect_tolerance:
            continue
        fill = area / float(w * h)
        if not (settings.landmark_fill_min <= fill <= settings.landmark_fill_max):
            continue
        # A frame has a hole: the middle half of the box (inside the 70 % inner square of the
        # landmark) must be free of landmark colour. A sticker with a highlight is not.
        inner = labels[y + h // 4 : y + h - h // 4, x + w // 4 : x + w - w // 4]
        if np.mean(inner == index) > 0.1:
            continue
        if hls is not None:
            component = labels[y : y + h, x : x + w] == index
            if not _colour_ok(hls[y : y + h, x : x + w][component], settings):
                continue
        score = float(max(0.0, 1.0 - aspect_error / settings.landmark_aspect_tolerance))
        if best is None or score > best.score:
            best = Detection((x + (w - 1) / 2.0, y + (h - 1) / 2.0), (x, y, w, h), score, method)
    return best
