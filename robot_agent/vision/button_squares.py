"""Square buttons on a cabin panel, for the paper's candidate search (3.4.2).

The Hough circle search (`panel.find_button_circles`) finds round buttons only. Square
buttons are closed four-sided contours of about a button's size: the regions that the
frame's edges (Canny, dilated) enclose, simplified to polygons, kept when
convex with four corners, about as wide as high (perspective up to 15°) and filling
their bounding box. Nested squares (a bezel around a face) count once, as the outer one.
Each is returned as a `ButtonCircle` of half its side, so the label places beside and on
it are looked for exactly as for a round button.
"""

from __future__ import annotations

import cv2
import numpy as np

from robot_agent.vision.panel import PROPOSAL_HEIGHT, ButtonCircle

MIN_FILL = 0.8  # contour area over its bounding box
ASPECT = (0.7, 1.4)  # width over height


def find_button_squares(
    stretched: np.ndarray, radius_range: tuple[float, float]
) -> list[ButtonCircle]:
    """Square buttons as (centre, half side) in input pixels; `radius_range` as for circles
    (half the side as a fraction of the image height)."""
    height = stretched.shape[0]
    scale = min(1.0, PROPOSAL_HEIGHT / height)
    small = (
        cv2.resize(stretched, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        if scale < 1.0
        else stretched
    )
    small = cv2.GaussianBlur(small, (3, 3), 0.8)
    h = small.shape[0]
    min_half, max_half = radius_range[0] * h, radius_range[1] * h
    found: list[tuple[float, float, float]] = []
    # Edges closed into outlines: a face's edge against its bezel or the plate, whatever
    # the polarity and the light gradient across the panel.
    masks = []
    for low, high in ((40, 120), (20, 60)):  # a strong and a faint edge set
        edges = cv2.dilate(cv2.Canny(small, low, high), np.ones((3, 3), np.uint8))
        masks.append(255 - edges)
    for mask in masks:
        contours, _ = cv2.findContours(mask, cv2.RETR_LIST, cv2.CHAIN_APPROX_SIMPLE)
        for contour in contours:
            x, y, w, hh = cv2.boundingRect(contour)
            if not (2 * min_half <= max(w, hh) <= 2 * max_half):
                continue
            if not ASPECT[0] <= w / max(hh, 1) <= ASPECT[1]:
                continue
            area = cv2.contourArea(contour)
            if area < MIN_FILL * w * hh:
                continue
            polygon = cv2.approxPolyDP(contour, 0.06 * cv2.arcLength(contour, True), True)
            if len(polygon) != 4 or not cv2.isContourConvex(polygon):
                continue
            found.append((x + w / 2.0, y + hh / 2.0, max(w, hh) / 2.0))
    kept: list[tuple[float, float, float]] = []
    for x, y, r in sorted(found, key=lambda c: -c[2]):  # outer squares first
        if all(np.hypot(x - kx, y - ky) >= kr for kx, ky, kr in kept):
            kept.append((x, y, r))
    if not kept:
        return []
    # A panel's buttons are one size; where only a face (not its bezel) closed into an
    # outline, its half side is too small for the label places: take the panel's largest
    # common size, the upper quartile.
    common = float(np.percentile([r for _, _, r in kept], 75))
    return [
        ButtonCircle(x / scale, y / scale, (common if 0.5 * common <= r <= common else r) / scale)
        for x, y, r in kept
    ]


def panel_buttons(
    circles: list[ButtonCircle], squares: list[ButtonCircle], shape: str | None
) -> list[ButtonCircle]:
    """The proposals to look for labels at: circles, and squares unless the panel's
    buttons are known to be round.

    A circle the Hough search fits inside a square button is no button of its own. A
    square label plaque beside a round button is a proposal too; the reader drops it as
    a label (`panel_answer.label_fits`).
    """
    if shape == "round":
        return circles
    free = [c for c in circles if all(np.hypot(c.x - s.x, c.y - s.y) >= s.r for s in squares)]
    return squares + free
