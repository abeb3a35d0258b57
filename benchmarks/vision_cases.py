"""Panel frames with known answers, shared by the calibration and the benchmark (issue 18).

A case is one frame, the floors to ask for in it, the profile a map editor would write for
it, the side of each floor's button in pixels, and a judge that says whether a press
point is the floor's button (hit), another button (wrong; the LED display counts as
wrong) or nothing (miss).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import cv2
import numpy as np
from vision_photos import FLOOR, load_split

from robot_agent.sim.panel_render import render_panel_frame
from robot_agent.sim.panel_render_varied import DISPLAY, render_varied_panel
from robot_agent.vision.panel_profile import ReadingProfile

Point = tuple[float, float]
# The first renderer's panels (as in vision_panel.py).
CABIN_PANELS = (
    ["B1", "G", "1", "2", "3", "4", "5", "6"],
    ["1", "2", "3", "4", "5"],
    ["P2", "P1", "L", "2", "3", "4", "5", "6"],
)
# Seeds: the first renderer's benchmark used 0-499 in earlier sessions; tuning draws
# from these ranges, the held-out ranges are only measured.
TUNING_SEEDS = {"cabin": range(5_000, 5_200), "varied": range(0, 300)}
HELD_OUT_SEEDS = {"cabin": range(800_000, 800_250), "varied": range(900_000, 900_250)}
NUMBER = re.compile(r"^-?\d+$")


@dataclass(frozen=True)
class Case:
    source: str  # "photo", "cabin" or "varied"
    name: str
    image: np.ndarray
    mirrored: bool
    floors: list[str]
    profile: ReadingProfile
    sides: dict[str, float]  # floor -> its button's side in pixels
    judge: Callable[[str, Point | None], str]


def _inside(point: Point, box: tuple[float, float, float, float]) -> bool:
    x, y, w, h = box
    return x <= point[0] <= x + w and y <= point[1] <= y + h


def photo_cases(split: str, start: int = 0, limit: int | None = None) -> Iterator[Case]:
    """The photographs of `split` with floor buttons; the profile is the floors' labels
    (the label side unknown: most are on the buttons, some beside them)."""
    for path, boxes in load_split(split, limit, start):
        floors = sorted({b[0] for b in boxes if FLOOR.match(b[0])})
        if not floors:
            continue
        image = cv2.imread(str(path))
        h, w = image.shape[:2]
        pixel_boxes = [
            (name, (x0 * w, y0 * h, (x1 - x0) * w, (y1 - y0) * h)) for name, x0, y0, x1, y1 in boxes
        ]

        def judge(floor: str, point: Point | None, pixel_boxes: list = pixel_boxes) -> str:
            if point is None:
                return "miss"
            inside = {name for name, box in pixel_boxes if _inside(point, box)}
            if floor in inside:
                return "hit"
            return "wrong" if inside else "miss"

        sides = {f: min(max(b[2], b[3]) for name, b in pixel_boxes if name == f) for f in floors}
        yield Case(
            "photo", path.name, image, False, floors, ReadingProfile(tuple(floors)), sides, judge
        )


def _rendered_judge(truth) -> Callable[[str, Point | None], str]:
    def judge(floor: str, point: Point | None) -> str:
        if point is None:
            return "miss"
        for button in truth.buttons:
            if _inside(point, button.bbox):
                return "hit" if button.label == floor else "wrong"
        display = truth.label_boxes.get(DISPLAY)
        return "wrong" if display is not None and _inside(point, display) else "miss"

    return judge


def rendered_cases(source: str, seeds: range) -> Iterator[Case]:
    """Frames of the first renderer ("cabin") or the varied one, every floor asked;
    half mirrored (the Kinect's stream), the profile with the true label side."""
    for seed in seeds:
        mirrored = seed % 2 == 1
        if source == "cabin":
            floors = CABIN_PANELS[seed % len(CABIN_PANELS)]
            side = "on" if seed % 4 == 3 else "left"
            image, _, truth = render_panel_frame(
                seed, floors, mirrored=mirrored, label_position=side
            )
        else:
            image, _, truth = render_varied_panel(seed, mirrored=mirrored)
            floors = [b.label for b in truth.buttons]
            side = _side_of(truth)
        profile = ReadingProfile(tuple(floors), side)  # type: ignore[arg-type]
        sides = {b.label: float(max(b.bbox[2], b.bbox[3])) for b in truth.buttons}
        yield Case(
            source,
            f"{source}-{seed}",
            image,
            mirrored,
            list(floors),
            profile,
            sides,
            _rendered_judge(truth),
        )


def _side_of(truth) -> str:
    """Where the varied renderer put the labels (from the truth: label box vs button)."""
    button = truth.buttons[0]
    lx, _, lw, _ = truth.label_boxes[button.label]
    bx = button.center_px[0]
    centre = lx + lw / 2
    if abs(centre - bx) < 0.5 * button.bbox[2]:
        return "on"
    left_in_image = centre < bx
    return "left" if left_in_image != truth.mirrored else "right"
