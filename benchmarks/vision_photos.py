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
    split: str, limit: int | None
) -> list[tuple[Path, list[tuple[str, float, float, float, float]]]]:
    root = dataset_dir()
    names = yaml.safe_load((root / "data.yaml").read_text())["names"]
    items = []
    for image in sorted((root / split / "images").glob("*.jpg"))[:limit]:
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


def main(split: str = "valid", limit: int | None = None) -> None:
    # Unknown buildings: no floor aliases (an alias would turn "0" into "G" on these).
    reader = PanelReader(VisionSettings(floor_aliases={}))
    reader.engine.warm_up()
    counts = {k: {"hit": 0, "wrong": 0, "miss": 0} for k in ("ours", "whole-image OCR")}
    elapsed = {"ours": 0.0, "whole-image OCR": 0.0}
    items = load_split(split, limit)
    queries = 0
    for path, boxes in items:
        image = cv2.imread(str(path))
        h, w = image.shape[:2]
        floors = sorted({b[0] for b in boxes if FLOOR.match(b[0])})
        if not floors:
            continue
        start = time.perf_counter()
        whole = reader.engine.read_whole_image(image)
        elapsed["whole-image OCR"] += time.perf_counter() - start
        start = time.perf_counter()
        # The reader's "faces" layout, once per image for all its floors: labels read on
        # button faces; text components anywhere only when a floor is not found on a face.
        answers = reader.face_answers(image, floors)
        elapsed["ours"] += time.perf_counter() - start
        for wanted in floors:
            queries += 1
            answer = answers[wanted]
            if answer is not None:
                bx, by, bw, bh = answer[1]
                counts["ours"][_score((bx + bw / 2, by + bh / 2), wanted, boxes, w, h)] += 1
            else:
                counts["ours"]["miss"] += 1
            base = [(r.score, box) for box, r in whole if normalise_label(r.text) == wanted]
            if base:
                _, box = max(base, key=lambda t: t[0])
                counts["whole-image OCR"][_score(box.mean(axis=0), wanted, boxes, w, h)] += 1
            else:
                counts["whole-image OCR"]["miss"] += 1
    print(f"real photographs: {split}/, {len(items)} images, {queries} floor-button queries")
    print("(Elevator Button Recognition v1, sun-moon-university, Roboflow Universe, CC BY 4.0)")
    print(f"{'method':18}{'hit':>8}{'wrong btn':>11}{'ms/image':>10}")
    for method, c in counts.items():
        print(
            f"{method:18}{100 * c['hit'] / queries:7.1f}%{100 * c['wrong'] / queries:10.1f}%"
            f"{1000 * elapsed[method] / len(items):10.0f}"
        )


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--split", default="valid", help="valid (report) or train (tuning)")
    parser.add_argument("--limit", type=int, default=None, help="first N images only")
    args = parser.parse_args()
    main(args.split, args.limit)
