"""Button faces in photographs: closed, square-ish outlines whose middle carries the label.

Real cabin panels (the elevator-panels dataset) have round, square and rounded-square
buttons, lit rings and plain faces, with the label engraved or printed on the face. A
Hough circle search finds few of them; this proposer takes the outlines of any compact,
convex shape of button size from edges (two Canny levels) and from an adaptive threshold
in both polarities, drops near-duplicates, and crops the inner part of each face, where
the label is, for the recogniser (3.4.2, labels on the button). Limits were chosen on the
dataset's train/ split only.
"""

from __future__ import annotations

import cv2
import numpy as np

Box = tuple[int, int, int, int]  # x, y, w, h

# A button's side as a fraction of the image side, and its aspect ratio limits.
SIDE_RANGE = (0.035, 0.3)
ASPECT_RANGE = (0.6, 1.6)
# The outline's convex hull must fill this share of its box (a ring, a square, a blob).
HULL_FILL_MIN = 0.6
CANNY_LEVELS = ((40, 120), (15, 45))
ADAPTIVE_C = 5
# Two outlines are the same button above this overlap (intersection over union).
SAME_BUTTON_IOU = 0.7
# The label sits inside the face: this share of the box is cut from each side.
FACE_MARGIN = 0.25
WIDE_MARGIN = 0.1
MAX_FACES = 40


def box_iou(a: Box, b: Box) -> float:
    """Intersection over union of two (x, y, w, h) boxes."""
    x0, y0 = max(a[0], b[0]), max(a[1], b[1])
    x1, y1 = min(a[0] + a[2], b[0] + b[2]), min(a[1] + a[3], b[1] + b[3])
    inter = max(0, x1 - x0) * max(0, y1 - y0)
    union = a[2] * a[3] + b[2] * b[3] - inter
    return inter / union if union > 0 else 0.0


def _outline_maps(stretched: np.ndarray) -> list[np.ndarray]:
    """Binary maps whose contours are candidate button outlines."""
    smooth = cv2.GaussianBlur(stretched, (3, 3), 0)
    dilate = np.ones((2, 2), np.uint8)
    maps = [cv2.dilate(cv2.Canny(smooth, low, high), dilate) for low, high in CANNY_LEVELS]
    block = max(15, (stretched.shape[0] // 12) | 1)
    for polarity in (cv2.THRESH_BINARY, cv2.THRESH_BINARY_INV):
        maps.append(
            cv2.adaptiveThreshold(
                smooth, 255, cv2.ADAPTIVE_THRESH_MEAN_C, polarity, block, ADAPTIVE_C
            )
        )
    return maps


def find_button_faces(stretched: np.ndarray, max_faces: int = MAX_FACES) -> list[Box]:
    """Boxes of button-sized, compact, convex outlines, largest first, duplicates dropped."""
    height, width = stretched.shape
    boxes: list[Box] = []
    for outline in _outline_maps(stretched):
        contours, _ = cv2.findContours(outline, cv2.RETR_LIST, cv2.CHAIN_APPROX_SIMPLE)
        for contour in contours:
            x, y, w, h = cv2.boundingRect(contour)
            if not (
                SIDE_RANGE[0] * height <= h <= SIDE_RANGE[1] * height
                and SIDE_RANGE[0] * width <= w <= SIDE_RANGE[1] * width
                and ASPECT_RANGE[0] <= w / h <= ASPECT_RANGE[1]
            ):
                continue
            if cv2.contourArea(cv2.convexHull(contour)) < HULL_FILL_MIN * w * h:
                continue
            boxes.append((x, y, w, h))
    boxes.sort(key=lambda b: -b[2] * b[3])
    kept: list[Box] = []
    for box in boxes:
        if all(box_iou(box, other) < SAME_BUTTON_IOU for other in kept):
            kept.append(box)
    return kept[:max_faces]


def _ink(crop: np.ndarray) -> tuple[np.ndarray, bool]:
    """(ink mask, bright text?): Otsu's split of a face, the minority side being the ink."""
    otsu, _ = cv2.threshold(crop, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    bright = crop > otsu
    bright_text = bool(np.mean(bright) < 0.5)
    return (bright if bright_text else ~bright), bright_text


def face_crop(stretched: np.ndarray, box: Box, margin: float = FACE_MARGIN) -> np.ndarray:
    """The middle of a button face, stretched, as dark text on a light ground.

    The label's ink is the minority of the face: when most of the crop is darker than
    Otsu's threshold the text is light on dark and the crop is inverted (3.4.2). When ink
    touches the crop's left or right edge (a wide label such as "46" or "B1"), that side
    is widened to WIDE_MARGIN, so the recogniser does not read a "6" or a "1" alone.
    """
    x, y, w, h = box
    dy = round(margin * h)
    left = right = round(margin * w)
    rows = slice(y + dy, y + h - dy)
    crop = cv2.normalize(stretched[rows, x + left : x + w - right], None, 0, 255, cv2.NORM_MINMAX)
    ink, _ = _ink(crop)
    middle = ink[ink.shape[0] // 4 : ink.shape[0] - ink.shape[0] // 4]
    if middle.size and (middle[:, 0].any() or middle[:, -1].any()):
        wide = round(WIDE_MARGIN * w)
        left = wide if middle[:, 0].any() else left
        right = wide if middle[:, -1].any() else right
        crop = cv2.normalize(
            stretched[rows, x + left : x + w - right], None, 0, 255, cv2.NORM_MINMAX
        )
    _, bright_text = _ink(crop)
    return 255 - crop if bright_text else crop
