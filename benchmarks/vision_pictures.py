"""Write one picture per vision stage (rendered and real frames) into docs/vision/."""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from robot_agent.sim.panel_render import render_entry_frame, render_panel_frame
from robot_agent.vision.entry import detect_entry_button, landmark_mask
from robot_agent.vision.likeliest_button import likeliest_button
from robot_agent.vision.ocr import TextRead
from robot_agent.vision.panel import Layout, PanelMatch, PanelReader, PanelStages
from robot_agent.vision.panel_layout import implied_floors
from robot_agent.vision.settings import VisionSettings

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "docs" / "vision"


def _write_match(image: np.ndarray, floor: str, match: PanelMatch | None, name: str) -> None:
    """The frame with the answer's box and score drawn on it (unchanged when none)."""
    result = image.copy()
    if match is not None:
        x, y, w, h = match.bbox
        cv2.rectangle(result, (x, y), (x + w, y + h), (0, 0, 255), 2)
        cv2.putText(
            result,
            f"{floor}: {match.score:.2f}",
            (x, max(12, y - 4)),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.5,
            (0, 0, 255),
            1,
        )
    cv2.imwrite(str(OUT / name), result)


def _panel_pictures(
    reader: PanelReader,
    image: np.ndarray,
    floor: str,
    prefix: str,
    mirrored: bool = False,
    layout: Layout = "auto",
) -> None:
    stages: list[PanelStages] = []
    match = reader.find_floor_button(image, floor, mirrored=mirrored, layout=layout, stages=stages)
    stage = stages[0]
    cv2.imwrite(str(OUT / f"{prefix}_1_input.png"), image)
    cv2.imwrite(str(OUT / f"{prefix}_2_stretched.png"), stage.stretched)
    proposals = cv2.cvtColor(stage.stretched, cv2.COLOR_GRAY2BGR)
    for b in stage.buttons:
        cv2.circle(proposals, (round(b.x), round(b.y)), round(b.r), (0, 0, 255), 1)
    cv2.imwrite(str(OUT / f"{prefix}_3_buttons.png"), proposals)
    cv2.imwrite(str(OUT / f"{prefix}_4_ink.png"), stage.ink_mask)
    candidates = cv2.cvtColor(stage.stretched, cv2.COLOR_GRAY2BGR)
    for c, r in zip(stage.candidates, stage.reads, strict=True):
        x, y, w, h = c.bbox
        cv2.rectangle(
            candidates, (x, y), (x + w, y + h), (0, 0, 255) if c.bright_text else (0, 200, 0), 1
        )
        if r.score >= reader.settings.ocr_min_score:
            cv2.putText(
                candidates,
                r.text,
                (x, max(8, y - 2)),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.4,
                (255, 0, 0),
                1,
            )
    cv2.imwrite(str(OUT / f"{prefix}_5_candidates_ocr.png"), candidates)
    _write_match(image, floor, match, f"{prefix}_6_match.png")


def _photo_pictures(reader: PanelReader, image: np.ndarray, floor: str) -> None:
    """The "faces" layout on a real photograph: input, centre map, read buttons, match."""
    cv2.imwrite(str(OUT / "photo_1_input.png"), image)
    maps = reader.detector.maps(image)
    heat = (255 / (1 + np.exp(-maps[0]))).astype(np.uint8)
    heat = cv2.resize(heat, (image.shape[1], image.shape[0]), interpolation=cv2.INTER_NEAREST)
    cv2.imwrite(
        str(OUT / "photo_2_centre_map.png"),
        cv2.addWeighted(image, 0.4, cv2.applyColorMap(heat, cv2.COLORMAP_JET), 0.6, 0),
    )
    reads = image.copy()
    for (x, y, w, h), read in reader.read_buttons(image):
        cv2.rectangle(reads, (x, y), (x + w, y + h), (0, 200, 0), 1)
        cv2.putText(
            reads, read.text, (x, max(8, y - 2)), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 0, 0), 1
        )
    cv2.imwrite(str(OUT / "photo_3_buttons_read.png"), reads)
    match = reader.find_floor_button(image, floor, layout="faces")
    _write_match(image, floor, match, "photo_4_match.png")


def _marked_reads(
    image: np.ndarray,
    buttons: list[tuple[tuple[int, int, int, int], TextRead]],
    cut: float,
    marked: dict[int, str],
    font_scale: float,
) -> np.ndarray:
    """The photograph at 2x (its labels are small): the buttons in `marked` in red with
    their text, the other confident reads (score >= cut) in blue."""
    big = cv2.resize(image, None, fx=2, fy=2, interpolation=cv2.INTER_CUBIC)
    for k, ((x, y, w, h), read) in enumerate(buttons):
        if k in marked:
            colour, text = (0, 0, 255), marked[k]
        elif read.score >= cut and read.text:
            colour, text = (255, 0, 0), read.text
        else:
            continue
        cv2.rectangle(big, (2 * x, 2 * y), (2 * (x + w), 2 * (y + h)), colour, 2)
        cv2.putText(
            big, text, (2 * x, max(12, 2 * y - 4)), cv2.FONT_HERSHEY_SIMPLEX, font_scale, colour, 2
        )
    return big


def _layout_picture(reader: PanelReader, photos: list[Path]) -> None:
    """The first photograph where the layout places floors: confident reads in blue,
    placed floors in red (2x, the labels are small)."""
    cut = reader.settings.photo_min_score
    for path in photos:
        image = cv2.imread(str(path))
        buttons = reader.read_buttons(image)
        placed = implied_floors(buttons, cut)
        if len(placed) < 3:
            continue
        big = _marked_reads(image, buttons, cut, placed, font_scale=0.6)
        cv2.imwrite(str(OUT / "photo_5_layout.png"), big)
        return


def _likeliest_picture(reader: PanelReader, split: str) -> None:
    """The first photograph where two of its floors go to the button most likely to show
    them: confident reads in blue, those answers in red with their probability and (in
    quotes) what the button read outright (2x)."""
    from vision_photos import FLOOR, load_split  # the benchmark's reading of the dataset

    cut = reader.settings.photo_min_score
    for path, boxes in load_split(split, None):
        image = cv2.imread(str(path))
        buttons = reader.read_buttons(image)
        floors = sorted({b[0] for b in boxes if FLOOR.match(b[0])})
        found = {floor: likeliest_button(buttons, floor, cut) for floor in floors}
        found = {floor: k for floor, k in found.items() if k is not None}
        if len(found) < 2:
            continue
        marked = {
            k: f"{floor} {buttons[k][1].probability_of(floor):.2f} '{buttons[k][1].text}'"
            for floor, k in found.items()
        }
        big = _marked_reads(image, buttons, cut, marked, font_scale=0.5)
        cv2.imwrite(str(OUT / "photo_6_likeliest.png"), big)
        return


def _entry_specular_pictures(settings: VisionSettings) -> None:
    """A highlight's halo ring passes the colour band but not the frame test."""
    image, _, _ = render_entry_frame(2, 0.5, lighting="specular")
    cv2.imwrite(str(OUT / "entry_4_specular_mask.png"), landmark_mask(image, "hsl", settings))
    found = detect_entry_button(image, settings=settings)
    if found is not None:
        x, y, w, h = found.bbox
        cv2.rectangle(image, (x, y), (x + w, y + h), (0, 0, 255), 2)
    cv2.imwrite(str(OUT / "entry_4b_specular_detection.png"), image)


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    settings = VisionSettings()
    image, _, _ = render_entry_frame(3, 0.5, lighting="sunlight")
    cv2.imwrite(str(OUT / "entry_1_input.png"), image)
    cv2.imwrite(str(OUT / "entry_2_hls_mask.png"), landmark_mask(image, "hsl", settings))
    cv2.imwrite(str(OUT / "entry_2b_rgb_mask.png"), landmark_mask(image, "rgb", settings))
    found = detect_entry_button(image, settings=settings)
    result = image.copy()
    if found is not None:
        x, y, w, h = found.bbox
        cv2.rectangle(result, (x, y), (x + w, y + h), (0, 0, 255), 2)
        cv2.drawMarker(
            result, tuple(round(c) for c in found.center_px), (0, 0, 255), cv2.MARKER_CROSS, 20, 2
        )
    cv2.imwrite(str(OUT / "entry_3_detection.png"), result)
    _entry_specular_pictures(settings)
    reader = PanelReader(settings)
    panel, _, _ = render_panel_frame(
        11, ["B1", "G", "1", "2", "3", "4", "5", "6"], mirrored=True, lighting="normal"
    )
    _panel_pictures(reader, panel, "3", "panel", mirrored=True)
    dataset = Path(
        os.environ.get(
            "LABFLEET_PANEL_DATASET", REPO / ".." / "shared" / "datasets" / "elevator-panels"
        )
    )
    photos = sorted((dataset / "valid" / "images").glob("*.jpg"))
    if photos:
        photo_reader = PanelReader(VisionSettings(floor_aliases={}), engine=reader.engine)
        _photo_pictures(photo_reader, cv2.imread(str(photos[1])), "7")
        _layout_picture(photo_reader, photos)
        _likeliest_picture(photo_reader, "valid")
    print(f"pictures written to {OUT}")


if __name__ == "__main__":
    main()
