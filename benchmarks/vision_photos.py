"""Floor buttons on real photographs (elevator-panels/valid) vs whole-image OCR.

Dataset: "Elevator Button Recognition" v1 by sun-moon-university, Roboflow Universe,
CC BY 4.0. Path from LABFLEET_PANEL_DATASET (default ../shared/datasets/elevator-panels).
"""

from __future__ import annotations

import argparse
import os
import re
import time
from pathlib import Path

import cv2
import yaml

from robot_agent.vision.labels import normalise_label
from robot_agent.vision.panel import PanelReader
from robot_agent.vision.settings import VisionSettings

FLOOR = re.compile(r"^(-?\d{1,3}[A-Z]?|[A-Z]{1,2}\d{0,2}[A-Z]?)$")
REPO = Path(__file__).resolve().parents[1]


def dataset_dir() -> Path:
    return Path(
        os.environ.get(
            "LABFLEET_PANEL_DATASET", REPO / ".." / "shared" / "datasets" / "elevator-panels"
        )
    )


def load_split(
    split: str, limit: int | None, start: int = 0
) -> list[tuple[Path, list[tuple[str, float, float, float, float]]]]:
    root = dataset_dir()
    names = yaml.safe_load((root / "data.yaml").read_text())["names"]
    items = []
    images = sorted((root / split / "images").glob("*.jpg"))[start:]
    for image in images[:limit]:
        label_file = root / split / "labels" / (image.stem + ".txt")
        boxes = []
        for line in label_file.read_text().splitlines() if label_file.exists() else []:
            c, cx, cy, w, h = line.split()
            boxes.append(
                (
                    names[int(c)],
                    float(cx) - float(w) / 2,
                    float(cy) - float(h) / 2,
                    float(cx) + float(w) / 2,
                    float(cy) + float(h) / 2,
                )
            )
        items.append((image, boxes))
    return items


def _score(center, wanted, boxes, width, height) -> str:
    u, v = center[0] / width, center[1] / height
    inside = {b[0] for b in boxes if b[1] <= u <= b[3] and b[2] <= v <= b[4]}
    if wanted in inside:
        return "hit"
    return "wrong" if inside else "miss"


def main(
    split: str = "valid",
    limit: int | None = None,
    start: int = 0,
    baseline: bool = True,
    sweep: bool = False,
) -> None:
    # Unknown buildings: no floor aliases (an alias would turn "0" into "G" on these).
    settings = VisionSettings(floor_aliases={})
    reader = PanelReader(settings)
    reader.engine.warm_up()
    # Buttons are read once per image; the answers at each cut (the setting's, or each of
    # the sweep's) come from the same reads, so the rows differ only by the cut.
    cuts = [settings.photo_min_score]
    if sweep:
        cuts = sorted({0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, *cuts})
    ours = {cut: {"hit": 0, "wrong": 0, "miss": 0} for cut in cuts}
    counts = {"hit": 0, "wrong": 0, "miss": 0}
    elapsed = {"ours": 0.0, "whole-image OCR": 0.0}
    items = load_split(split, limit, start)
    photos = []
    for path, boxes in items:
        floors = sorted({b[0] for b in boxes if FLOOR.match(b[0])})
        if floors:
            photos.append((cv2.imread(str(path)), boxes, floors))
    # Each method times its own pass: between the other's images it would also pay for the
    # other's onnxruntime threads still spinning (rapidocr's do), about twice its time.
    whole_reads = []
    for image, _, _ in photos if baseline else []:
        begin = time.perf_counter()
        whole_reads.append(reader.engine.read_whole_image(image))
        elapsed["whole-image OCR"] += time.perf_counter() - begin
    queries = 0
    for i, (image, boxes, floors) in enumerate(photos):
        h, w = image.shape[:2]
        whole = whole_reads[i] if baseline else []
        begin = time.perf_counter()
        # The reader's "faces" layout, once per image for all its floors.
        buttons = reader.read_buttons(image)
        answers = {cut: reader.face_answers(image, floors, False, cut, buttons) for cut in cuts}
        elapsed["ours"] += time.perf_counter() - begin
        for wanted in floors:
            queries += 1
            for cut in cuts:
                answer = answers[cut][wanted]
                outcome = "miss"
                if answer is not None:
                    bx, by, bw, bh = answer[1]
                    outcome = _score((bx + bw / 2, by + bh / 2), wanted, boxes, w, h)
                ours[cut][outcome] += 1
            base = [(r.score, box) for box, r in whole if normalise_label(r.text) == wanted]
            if base:
                _, box = max(base, key=lambda t: t[0])
                counts[_score(box.mean(axis=0), wanted, boxes, w, h)] += 1
    print(
        f"real photographs: {split}/, {len(items)} images ({len(photos)} with floor buttons), "
        f"{queries} floor-button queries"
    )
    print("(Elevator Button Recognition v1, sun-moon-university, Roboflow Universe, CC BY 4.0)")
    print(f"{'method':24}{'hit':>8}{'wrong btn':>11}{'ms/image':>10}  (hit, wrong buttons)")

    def row(name: str, hit: int, wrong: int, seconds: float) -> None:
        print(
            f"{name:24}{100 * hit / queries:7.1f}%{100 * wrong / queries:10.2f}%"
            f"{1000 * seconds / len(photos):10.0f}  ({hit}, {wrong})"
        )

    for cut, c in ours.items():
        row(f"ours (score >= {cut:.2f})", c["hit"], c["wrong"], elapsed["ours"])
    if baseline:
        row("whole-image OCR", counts["hit"], counts["wrong"], elapsed["whole-image OCR"])


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--split", default="valid", help="valid (report) or train (tuning)")
    parser.add_argument("--start", type=int, default=0, help="skip the first N images")
    parser.add_argument("--limit", type=int, default=None, help="first N images only")
    parser.add_argument("--no-baseline", action="store_true", help="skip whole-image OCR")
    parser.add_argument("--sweep", action="store_true", help="hit/wrong at several cuts")
    args = parser.parse_args()
    main(args.split, args.limit, args.start, not args.no_baseline, args.sweep)
