"""A second panel renderer with more variety than `render.render_panel_frame` (issue 18).

Panels as different buildings have them: labels left of, right of or on their buttons,
round and square buttons, brushed metal and plastic plates, dark and light buttons, floor
labels as buildings write them (`-1`, `0`, `EG`, `UG`, `B1`, `P1`, `G`, `L`, `M`, with a
star beside the main floor's), braille dots under the labels, an LED floor display above
the buttons that shows a floor label and must never be pressed; lit by the shared lighting
model plus a gain and a colour cast; seen from 45-60 cm under up to ±15° yaw and ±9° pitch.

Benchmarks keep a fixed seed range out of any tuning (`HELD_OUT_SEEDS`); tuning and tests
use seeds below it. Same arguments, same frame.
"""

from __future__ import annotations

from typing import Literal

import cv2
import numpy as np

from robot_agent.sim.panel_render import (
    HEIGHT,
    WIDTH,
    ButtonTruth,
    FrameTruth,
    Lighting,
    _apply_lighting,
    _brushed_metal,
    _draw_label,
    _lighting_for,
    _mirror,
    _sensor_depth,
    _truth,
    _wall,
    _wall_view,
)

Side = Literal["left", "right", "on"]
Shape = Literal["round", "square"]

# Seeds of the held-out panels (benchmarks only; never used to choose a threshold).
HELD_OUT_SEEDS = range(900_000, 900_500)
# Label sets as buildings write them (German, US, UK, parking levels, mezzanine).
PANEL_LABELS: tuple[tuple[str, ...], ...] = (
    ("-1", "0", "1", "2"),
    ("UG", "EG", "1", "2", "3"),
    ("-2", "-1", "EG", "1", "2", "3"),
    ("B1", "G", "1", "2", "3", "4"),
    ("P1", "L", "M", "2", "3"),
    ("B2", "B1", "L", "2", "3", "4", "5", "6"),
    ("1", "2", "3", "4", "5", "6", "7", "8", "9", "10"),
)
RES = 0.0008  # metres per texture pixel
# The truth's `label_boxes` key of the LED display's box (pressing there is a wrong press).
DISPLAY = "<display>"
_FONTS = (
    cv2.FONT_HERSHEY_SIMPLEX,
    cv2.FONT_HERSHEY_DUPLEX,
    cv2.FONT_HERSHEY_TRIPLEX,
    cv2.FONT_HERSHEY_COMPLEX,
)


def _plastic(rng: np.random.Generator, shape: tuple[int, int], base: float) -> np.ndarray:
    """A matte plastic plate: one tint with fine grain."""
    tint = base * rng.uniform(0.9, 1.05, 3)
    grain = rng.normal(0, 2.5, shape).astype(np.float32)
    return cv2.merge([cv2.convertScaleAbs(grain, beta=float(c)) for c in tint])


def _star(texture: np.ndarray, centre: tuple[int, int], size: int, colour: tuple) -> None:
    angles = np.pi / 2 + np.arange(10) * np.pi / 5
    radius = np.where(np.arange(10) % 2 == 0, size, size * 0.45)
    pts = np.stack([centre[0] + radius * np.cos(angles), centre[1] - radius * np.sin(angles)], 1)
    cv2.fillPoly(texture, [np.round(pts).astype(np.int32)], colour, cv2.LINE_AA)


def _braille(
    texture: np.ndarray, rng: np.random.Generator, at: tuple[int, int], dot: int, colour: tuple
) -> None:
    """A braille cell or two (raised dots) below a label."""
    x, y = at
    for cell in range(int(rng.integers(1, 3))):
        for k in range(6):
            if rng.random() < 0.5:
                cx = x + cell * 4 * dot + (k // 3) * 2 * dot
                cy = y + (k % 3) * 2 * dot
                cv2.circle(texture, (cx, cy), dot // 2 + 1, colour, -1, cv2.LINE_AA)


def render_varied_panel(
    seed: int,
    floors: list[str] | tuple[str, ...] | None = None,
    mirrored: bool = False,
    side: Side | None = None,
    shape: Shape | None = None,
    distance_m: float | None = None,
    lighting: Lighting | None = None,
) -> tuple[np.ndarray, np.ndarray, FrameTruth]:
    """(BGR uint8 640x480, depth float32 metres, truth) of a varied cabin panel.

    Unset arguments are drawn from the seed: `floors` from `PANEL_LABELS`, the label
    `side` (as a person facing the panel sees it), the button `shape`, the distance
    (0.45-0.6 m). The truth holds the floor buttons; the display's box is
    `truth.label_boxes[DISPLAY]`.
    """
    rng = np.random.default_rng(seed)
    labels = list(floors or PANEL_LABELS[int(rng.integers(len(PANEL_LABELS)))])
    side = side or ("left", "right", "on")[int(rng.integers(3))]
    shape = shape or ("round", "square")[int(rng.integers(2))]
    distance = distance_m if distance_m is not None else float(rng.uniform(0.45, 0.6))
    light = _lighting_for(lighting, rng, 1.5)
    columns = 1 if len(labels) <= 5 else 2
    rows = -(-len(labels) // columns)
    radius = 0.015 if side == "on" else float(rng.uniform(0.0115, 0.014))
    text_m = 0.016 if side == "on" else float(rng.uniform(0.018, 0.022))
    pitch_t, pitch_s = float(rng.uniform(0.048, 0.056)), 0.10
    label_dx = 0.04 if side == "left" else -0.04
    tex_shape = (700, 900)
    view, distance = _wall_view(rng, distance, RES, tex_shape, (0.04, 0.03), None)
    texture = _wall(rng, tex_shape)
    j0, i0 = view.texture_origin_px

    def px(s: float, t: float) -> tuple[int, int]:
        return round(j0 + s / RES), round(i0 + t / RES)

    panel_w = columns * pitch_s + 0.06
    display_h = 0.035
    panel_h = (rows + 1) * pitch_t + 0.05 + display_h
    top = -panel_h / 2
    tl, br = px(-panel_w / 2, top), px(panel_w / 2, top + panel_h)
    plate_shape = (br[1] - tl[1], br[0] - tl[0])
    metal = rng.random() < 0.5
    plate_level = float(rng.uniform(120, 190)) if metal else float(rng.uniform(60, 220))
    plate = (
        _brushed_metal(rng, plate_shape, plate_level)
        if metal
        else _plastic(rng, plate_shape, plate_level)
    )
    texture[tl[1] : br[1], tl[0] : br[0]] = plate
    dark_plate = plate_level < 110
    ink = (235, 235, 235) if dark_plate else (25, 25, 28)
    dark_buttons = rng.random() < 0.35
    face = (45, 45, 48) if dark_buttons else (200, 202, 205)
    face_ink = (235, 235, 235) if dark_buttons else (25, 25, 28)
    font = _FONTS[int(rng.integers(len(_FONTS)))]
    star_floor = next((f for f in labels if f in ("0", "EG", "G", "L")), None)
    r_px, text_px = round(radius / RES), round(text_m / RES)
    buttons: list[ButtonTruth] = []
    label_boxes: dict[str, tuple[int, int, int, int]] = {}
    s_offset = 0.02 if side == "left" else (-0.02 if side == "right" else 0.0)
    for index, label in enumerate(labels):
        column, row = index // rows, rows - 1 - index % rows
        s = -panel_w / 2 + 0.05 + column * pitch_s + s_offset + (0.01 if side == "on" else 0.0)
        t = top + display_h + 0.035 + row * pitch_t + pitch_t / 2
        centre = px(s, t)
        ring = (60, 60, 64) if not dark_buttons else (150, 150, 155)
        if shape == "round":
            cv2.circle(texture, centre, r_px + 4, ring, -1, cv2.LINE_AA)
            cv2.circle(texture, centre, r_px, face, -1, cv2.LINE_AA)
        else:
            cv2.rectangle(
                texture,
                (centre[0] - r_px - 4, centre[1] - r_px - 4),
                (centre[0] + r_px + 4, centre[1] + r_px + 4),
                ring,
                -1,
            )
            cv2.rectangle(
                texture,
                (centre[0] - r_px, centre[1] - r_px),
                (centre[0] + r_px, centre[1] + r_px),
                face,
                -1,
            )
        if side == "on":
            box = _draw_label(texture, label, centre, text_px, font, face_ink)
        else:
            label_centre = px(s - label_dx, t)
            box = _draw_label(texture, label, label_centre, text_px, font, ink)
            if rng.random() < 0.6:
                dot = max(2, round(0.0012 / RES))
                _braille(texture, rng, (box[0], box[1] + box[3] + 3 * dot), dot, ink)
        if label == star_floor and rng.random() < 0.7:
            # The main entrance floor's star, on the far side of the label from the button.
            away = -1 if side != "right" else 1
            sx = box[0] - round(0.006 / RES) if away < 0 else box[0] + box[2] + round(0.006 / RES)
            _star(
                texture,
                (sx, box[1] + box[3] // 2),
                round(0.004 / RES),
                ink if side != "on" else face_ink,
            )
        label_boxes[label] = box
        buttons.append(_truth(view, label, s, t, radius, radius))
    # An LED display above the buttons showing a floor label: it must never be pressed.
    d0, d1 = px(-0.03, top + 0.008), px(0.03, top + display_h - 0.004)
    cv2.rectangle(texture, d0, d1, (12, 12, 12), -1)
    shown = labels[int(rng.integers(len(labels)))]
    led = ((30, 30, 230), (40, 200, 255), (60, 230, 60))[int(rng.integers(3))]
    _draw_label(
        texture,
        shown,
        ((d0[0] + d1[0]) // 2, (d0[1] + d1[1]) // 2),
        text_px,
        cv2.FONT_HERSHEY_SIMPLEX,
        led,
    )
    label_boxes[DISPLAY] = (d0[0], d0[1], d1[0] - d0[0], d1[1] - d0[1])
    # Door open / close and alarm buttons in a row under the floors.
    t = top + display_h + 0.035 + rows * pitch_t + 0.02
    for k, colour in enumerate((face, face, (40, 190, 230))):
        centre = px(-panel_w / 2 + 0.035 + k * (panel_w - 0.07) / 2, t)
        cv2.circle(texture, centre, r_px, colour, -1, cv2.LINE_AA)
        if k < 2:
            d = r_px // 2
            sign = 1 if k == 0 else -1
            for part in (-1, 1):
                tip = (centre[0] + part * sign * 2, centre[1])
                base = centre[0] + part * sign * d
                pts = np.array([tip, (base, centre[1] - d), (base, centre[1] + d)], np.int32)
                cv2.fillConvexPoly(texture, pts, face_ink, cv2.LINE_AA)
    homography = view.homography()
    image = cv2.warpPerspective(
        texture,
        homography,
        (WIDTH, HEIGHT),
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    )
    image = _apply_lighting(image, light, rng)
    # Camera gain and a colour cast (white balance off).
    cast = rng.uniform(0.85, 1.15, 3) * rng.uniform(0.8, 1.2)
    image = cv2.convertScaleAbs(image.astype(np.float32) * cast.astype(np.float32)[None, None, :])
    depth = _sensor_depth(view, rng)
    projected = {}
    for label, (x, y, w, h) in label_boxes.items():
        corners = np.array([[x, y], [x + w, y], [x, y + h], [x + w, y + h]], np.float32)[None]
        pts = cv2.perspectiveTransform(corners, homography)[0]
        x0, y0 = np.floor(pts.min(axis=0)).astype(int)
        x1, y1 = np.ceil(pts.max(axis=0)).astype(int)
        projected[label] = (int(x0), int(y0), int(x1 - x0), int(y1 - y0))
    if mirrored:
        image = np.ascontiguousarray(image[:, ::-1])
        depth = np.ascontiguousarray(depth[:, ::-1])
        buttons = [_mirror(b) for b in buttons]
        projected = {k: (WIDTH - x - w, y, w, h) for k, (x, y, w, h) in projected.items()}
    truth = FrameTruth(buttons, mirrored, light, distance, projected)
    return image, depth, truth
