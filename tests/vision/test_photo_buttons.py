"""Floor buttons on real photographs (layout "faces": the learned detector and reader).

The photographs are 16 of elevator-panels valid/ ("Elevator Button Recognition" v1,
sun-moon-university, Roboflow Universe, CC BY 4.0; see data/elevator-panels/README.md),
never seen in training. A hit is a returned centre inside the labelled box of the floor.
"""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from robot_agent.vision.button_detector import (
    PANEL_RECOGNISER,
    ButtonDetector,
    button_crop,
    decode_detections,
)
from robot_agent.vision.panel import PanelReader
from robot_agent.vision.settings import VisionSettings

DATA = Path(__file__).with_name("data") / "elevator-panels"
FLOOR = re.compile(r"^(-?\d{1,3}[A-Z]?|[A-Z]{1,2}\d{0,2}[A-Z]?)$")
Boxes = list[tuple[str, float, float, float, float]]  # name, x0, y0, x1, y1 in pixels


def _photos() -> list[tuple[str, np.ndarray, Boxes]]:
    names = yaml.safe_load((DATA / "data.yaml").read_text())["names"]
    photos = []
    for path in sorted((DATA / "images").glob("*.jpg")):
        image = cv2.imread(str(path))
        h, w = image.shape[:2]
        boxes = []
        for line in (DATA / "labels" / f"{path.stem}.txt").read_text().splitlines():
            c, cx, cy, bw, bh = (float(v) for v in line.split())
            boxes.append(
                (
                    names[int(c)],
                    (cx - bw / 2) * w,
                    (cy - bh / 2) * h,
                    (cx + bw / 2) * w,
                    (cy + bh / 2) * h,
                )
            )
        photos.append((path.name, image, boxes))
    return photos


PHOTOS = _photos()


@pytest.fixture(scope="module")
def reader() -> PanelReader:
    # Unknown buildings: no aliases (an alias would accept "0" for "G" on these panels).
    return PanelReader(VisionSettings(floor_aliases={}))


def _outcome(center: tuple[float, float], wanted: str, boxes: Boxes) -> str:
    u, v = center
    inside = {name for name, x0, y0, x1, y1 in boxes if x0 <= u <= x1 and y0 <= v <= y1}
    if wanted in inside:
        return "hit"
    return "wrong" if inside else "miss"


def _ask_every_floor(reader: PanelReader, mirrored: bool) -> dict[str, int]:
    """Every labelled floor of every photo, one look per photo (as the benchmark asks)."""
    counts = {"hit": 0, "wrong": 0, "miss": 0}
    for _, image, boxes in PHOTOS:
        width = image.shape[1]
        if mirrored:
            image = np.ascontiguousarray(image[:, ::-1])
        floors = sorted({b[0] for b in boxes if FLOOR.match(b[0])})
        for floor, answer in reader.face_answers(image, floors, mirrored).items():
            if answer is None:
                counts["miss"] += 1
                continue
            x, y, w, h = answer[1]
            u, v = x + w / 2, y + h / 2
            counts[_outcome((width - u if mirrored else u, v), floor, boxes)] += 1
    return counts


def test_find_floor_button_answers_with_the_button_and_its_read(reader: PanelReader) -> None:
    """The CLI's call: one floor, the button's centre and box, what was read, a score."""
    hits = 0
    for _, image, boxes in PHOTOS[:6]:
        floors = sorted({b[0] for b in boxes if FLOOR.match(b[0])})
        for floor in floors[:3]:
            match = reader.find_floor_button(image, floor, layout="faces")
            if match is None:
                continue
            x, y, w, h = match.bbox
            assert match.center_px == pytest.approx((x + w / 2, y + h / 2), abs=1)
            assert 0 < match.score <= 1
            hits += _outcome(match.center_px, floor, boxes) == "hit"
    assert hits >= 6


def test_floor_buttons_are_found_and_seldom_wrong(reader: PanelReader) -> None:
    # These 16 photos are harder than valid/ on average (tiny, worn labels on some): the
    # reader finds 54 % of their floors with 4 % wrong, against 75 % / 1.6 % over valid/
    # (benchmarks/vision_photos.py). The bounds leave room, and fail if reading breaks.
    counts = _ask_every_floor(reader, mirrored=False)
    queries = sum(counts.values())
    assert queries > 60
    assert counts["hit"] >= 0.35 * queries, counts
    assert counts["wrong"] <= 0.07 * queries, counts


def test_label_probability_finds_floors_no_read_names_and_adds_no_wrong_button() -> None:
    # On these photos: 52 hits / 4 wrong without the step, 57 / 4 with it.
    def counts(on: bool) -> dict[str, int]:
        settings = VisionSettings(floor_aliases={}, photo_label_probability=on)
        return _ask_every_floor(PanelReader(settings), mirrored=False)

    without, with_step = counts(False), counts(True)
    assert with_step["hit"] >= without["hit"] + 3, (without, with_step)
    assert with_step["wrong"] <= without["wrong"], (without, with_step)


def test_a_mirrored_stream_gives_the_same_buttons(reader: PanelReader) -> None:
    plain = _ask_every_floor(reader, mirrored=False)
    mirrored = _ask_every_floor(reader, mirrored=True)
    assert abs(mirrored["hit"] - plain["hit"]) <= 0.05 * sum(plain.values()), (plain, mirrored)


def test_a_floor_that_is_not_on_the_panel_is_not_found(reader: PanelReader) -> None:
    absent = 0
    for _, image, boxes in PHOTOS:
        present = {b[0] for b in boxes}
        for floor in ("47", "P9", "B7"):
            if floor not in present:
                absent += 1
                assert reader.find_floor_button(image, floor, layout="faces") is None, floor
    assert absent > 40


def test_the_detector_finds_the_labelled_buttons() -> None:
    model = ButtonDetector()
    found = total = 0
    for _, image, boxes in PHOTOS:
        centres = [(x + w / 2, y + h / 2) for (x, y, w, h), _ in model.detect(image)]
        for name, x0, y0, x1, y1 in boxes:
            if FLOOR.match(name):
                total += 1
                found += any(x0 <= u <= x1 and y0 <= v <= y1 for u, v in centres)
    assert found >= 0.85 * total, (found, total)


def test_detections_decode_to_boxes_at_the_heatmap_peaks() -> None:
    maps = np.full((5, 20, 30), -9.0, np.float32)
    maps[3:5] = np.log(12.0)  # every cell: a 12 px button
    maps[0, 5, 7], maps[1, 5, 7], maps[2, 5, 7] = 3.0, 0.5, 0.25
    maps[0, 5, 8] = 1.0  # a weaker neighbour of the same peak is not a second button
    maps[0, 15, 20] = 0.0  # score 0.5
    found = decode_detections(maps, 0.2, 10, (80, 120))
    assert len(found) == 2
    (x, y, w, h), score = found[0]
    assert score == pytest.approx(1 / (1 + np.exp(-3.0)))
    assert (x + w / 2, y + h / 2) == pytest.approx((7.5 * 4, 5.25 * 4))
    assert (w, h) == pytest.approx((12.0, 12.0))
    assert decode_detections(maps, 0.6, 10, (80, 120))[0][1] == score


def test_a_button_crop_keeps_a_margin_and_stays_inside_the_frame() -> None:
    frame = np.zeros((100, 100, 3), np.uint8)
    assert button_crop(frame, (40, 40, 20, 10)).shape[:2] == (12, 24)
    assert button_crop(frame, (-5, 90, 20, 20)).shape[:2] == (12, 17)


def test_the_panel_recogniser_reads_crops_of_any_width() -> None:
    """The exported recogniser keeps a dynamic width (an export can bake one in)."""
    from robot_agent.vision.ocr import OcrEngine

    engine = OcrEngine(model=PANEL_RECOGNISER)
    crops = []
    for width in (30, 48, 80, 130):
        crop = np.full((48, width, 3), 235, np.uint8)
        cv2.putText(crop, "12", (4, 36), cv2.FONT_HERSHEY_SIMPLEX, 1.0, (20, 20, 20), 3)
        crops.append(crop)
    reads = engine.read(crops)
    assert len(reads) == 4
    assert any(r.text == "12" for r in reads), reads


def test_a_crop_reads_the_same_alone_and_beside_wider_crops() -> None:
    """Crops batch only with crops of their own input width (as in training), so a
    narrow crop is not padded out to its neighbour's width."""
    from robot_agent.vision.ocr import OcrEngine, recogniser_width

    engine = OcrEngine(model=PANEL_RECOGNISER)
    _, image, boxes = PHOTOS[0]
    _, x0, y0, x1, y1 = next(b for b in boxes if FLOOR.match(b[0]))
    narrow = button_crop(image, (x0, y0, x1 - x0, y1 - y0))
    wide = cv2.resize(narrow, None, fx=3.0, fy=1.0)
    assert recogniser_width(wide, 128) > recogniser_width(narrow, 128)
    alone = engine.read([narrow])[0]
    beside = engine.read([wide, narrow, wide])[1]
    assert beside.text == alone.text
    assert beside.score == pytest.approx(alone.score, abs=1e-5)


def test_a_stretched_recogniser_input_is_wider_by_the_stretch() -> None:
    from robot_agent.vision.ocr import recogniser_input, recogniser_width

    crop = np.full((24, 24, 3), 200, np.uint8)  # square: 48 x 48 unstretched
    assert recogniser_width(crop, 160) == 48
    assert recogniser_width(crop, 160, stretch=2.0) == 96
    assert recogniser_width(crop, 80, stretch=2.0) == 80  # never past max_width
    filled = recogniser_input(crop, 96, stretch=2.0)
    assert filled.shape == (3, 48, 96)
    assert np.all(filled[:, :, :96] != 0.0)  # the crop fills all 96 columns, no padding
    assert np.all(recogniser_input(crop, 96)[:, :, 48:] == 0.0)  # unstretched: 48 padded


def test_a_recogniser_file_says_how_it_reads_and_bad_metadata_is_named() -> None:
    from robot_agent.vision.ocr import OcrEngine, recogniser_form

    assert recogniser_form({"character": "1"}, "m.onnx") == {}
    assert recogniser_form({"stretch": "2", "max_width": "160"}, "m.onnx") == {
        "stretch": 2.0,
        "max_width": 160.0,
    }
    with pytest.raises(ValueError, match=r"m\.onnx: metadata stretch='wide' is not a number"):
        recogniser_form({"stretch": "wide"}, "m.onnx")
    with pytest.raises(ValueError, match="max_width=0"):
        recogniser_form({"max_width": "0"}, "m.onnx")
    engine = OcrEngine(model=PANEL_RECOGNISER)
    engine.warm_up()
    import onnxruntime as ort

    meta = ort.InferenceSession(str(PANEL_RECOGNISER)).get_modelmeta().custom_metadata_map
    assert engine.stretch == float(meta.get("stretch", 1.0))
    assert engine.max_width == int(float(meta.get("max_width", 128)))
