"""The elevator entry button, found by the coloured square landmark framed around it (3.4.1)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np

from robot_agent.vision.settings import VisionSettings, default_settings

Method = Literal["hsl", "rgb"]
Box = tuple[int, int, int, int]  # x, y, w, h

# The search runs on a copy downscaled by this factor (a quarter of the pixels), the box
# is refined at full resolution inside the coarse box grown by REFINE_MARGIN_PX.
COARSE = 2
REFINE_MARGIN_PX = 6
# Share of each corner patch of a candidate's box that the frame must cover.
CORNER_FILL_MIN = 0.25
_CLOSING = np.ones((3, 3), np.uint8)


@dataclass(frozen=True)
class Detection:
    """A found entry button: its landmark's pixel box, the button centre, and a 0..1 score."""

    center_px: tuple[float, float]
    bbox: Box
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


def _frame_like(component: np.ndarray) -> bool:
    """A square frame: an empty middle and filled corners (a sticker or a halo ring is not).

    `component` is the candidate's boolean mask inside its box. The middle half of the box
    lies inside the frame's 70 % hole; each corner (a sixth of the side, about the
    frame's 15 % width) is covered, which a round highlight halo's corners never are.
    """
    h, w = component.shape
    if component[h // 4 : h - h // 4, w // 4 : w - w // 4].mean() > 0.1:
        return False
    ch, cw = max(1, h // 6), max(1, w // 6)
    corners = (
        component[:ch, :cw],
        component[:ch, w - cw :],
        component[h - ch :, :cw],
        component[h - ch :, w - cw :],
    )
    return all(corner.mean() >= CORNER_FILL_MIN for corner in corners)


def _components(mask: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
    """Connected components after a small closing that bridges a specular streak."""
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, _CLOSING)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    return count, labels, stats


def _refine(bgr: np.ndarray, box: Box, method: Method, settings: VisionSettings) -> Box:
    """The landmark's box at full resolution, from the mask inside the scaled-up coarse box."""
    height, width = bgr.shape[:2]
    x, y, w, h = box
    x0, y0 = max(0, x - REFINE_MARGIN_PX), max(0, y - REFINE_MARGIN_PX)
    x1, y1 = min(width, x + w + REFINE_MARGIN_PX), min(height, y + h + REFINE_MARGIN_PX)
    count, _, stats = _components(landmark_mask(bgr[y0:y1, x0:x1], method, settings))
    if count < 2:
        return box
    largest = 1 + int(np.argmax(stats[1:count, cv2.CC_STAT_AREA]))
    rx, ry, rw, rh = (int(v) for v in stats[largest, :4])
    return x0 + rx, y0 + ry, rw, rh


def detect_entry_button(
    bgr: np.ndarray,
    method: Method = "hsl",
    settings: VisionSettings | None = None,
) -> Detection | None:
    """The entry button in a BGR frame, or None when no landmark passes every check.

    Steps (3.4.1 (c)-(f)), on a half-resolution copy: colour band mask (HLS by default,
    RGB as the paper's baseline), a small closing so a specular streak does not cut the
    frame, connected components, side length limits, squareness (aspect ratio), a
    frame-like fill ratio, an empty middle and filled corners, and a colour check of the
    component's pixels. When several pass, the most square one wins; its box is then
    refined at full resolution inside the scaled-up coarse box.
    """
    settings = settings or default_settings()
    if bgr.ndim != 3 or bgr.shape[2] != 3:
        raise ValueError(f"expected a BGR image (H, W, 3), got shape {bgr.shape}")
    height, width = bgr.shape[:2]
    small = cv2.resize(bgr, (width // COARSE, height // COARSE), interpolation=cv2.INTER_AREA)
    sx, sy = width / small.shape[1], height / small.shape[0]
    count, labels, stats = _components(landmark_mask(small, method, settings))
    hls = cv2.cvtColor(small, cv2.COLOR_BGR2HLS) if method == "hsl" else None
    side_min, side_max = settings.landmark_side_min_px / sx, settings.landmark_side_max_px / sx
    best: tuple[float, Box] | None = None
    for index in range(1, count):
        x, y, w, h, area = (int(v) for v in stats[index])
        if not (side_min <= min(w, h) and max(w, h) <= side_max):
            continue
        aspect_error = abs(w / h - 1.0)
        if aspect_error > settings.landmark_aspect_tolerance:
            continue
        fill = area / float(w * h)
        if not (settings.landmark_fill_min <= fill <= settings.landmark_fill_max):
            continue
        component = labels[y : y + h, x : x + w] == index
        if not _frame_like(component):
            continue
        if hls is not None and not _colour_ok(hls[y : y + h, x : x + w][component], settings):
            continue
        score = float(max(0.0, 1.0 - aspect_error / settings.landmark_aspect_tolerance))
        if best is None or score > best[0]:
            coarse = (
                int(x * sx),
                int(y * sy),
                int(np.ceil(w * sx)),
                int(np.ceil(h * sy)),
            )
            best = (score, coarse)
    if best is None:
        return None
    score, coarse = best
    x, y, w, h = _refine(bgr, coarse, method, settings)
    return Detection((x + (w - 1) / 2.0, y + (h - 1) / 2.0), (x, y, w, h), score, method)
