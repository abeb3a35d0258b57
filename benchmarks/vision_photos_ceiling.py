"""The recognisers on the dataset's own button boxes: a ceiling for any button proposer.

Each labelled floor button of elevator-panels, handed its exact box (cut as the panel
reader cuts a detected button, `button_crop`): does rapidocr's bundled recogniser read its
label, and does the recogniser fine-tuned on train/ (`training/`)? No proposer can beat
the recogniser it feeds.
"""

from __future__ import annotations

import argparse

import cv2
from vision_photos import FLOOR, load_split

from robot_agent.vision.button_detector import PANEL_RECOGNISER, button_crop
from robot_agent.vision.labels import normalise_label
from robot_agent.vision.ocr import OcrEngine


def main(split: str = "valid", limit: int | None = None) -> None:
    engines = {
        "bundled recogniser": OcrEngine(),
        "fine-tuned recogniser": OcrEngine(model=PANEL_RECOGNISER),
    }
    read = dict.fromkeys(engines, 0)
    buttons = 0
    for path, boxes in load_split(split, limit):
        image = cv2.imread(str(path))
        height, width = image.shape[:2]
        floors = [
            (name, (x0 * width, y0 * height, (x1 - x0) * width, (y1 - y0) * height))
            for name, x0, y0, x1, y1 in boxes
            if FLOOR.match(name)
        ]
        crops = [button_crop(image, box) for _, box in floors]
        buttons += len(floors)
        for key, engine in engines.items():
            reads = engine.read(crops)
            read[key] += sum(
                normalise_label(r.text) == name for (name, _), r in zip(floors, reads, strict=True)
            )
    print(f"recognisers on the labelled boxes: {split}/, {buttons} floor buttons")
    for key, count in read.items():
        print(f"{key:24}{100 * count / buttons:7.1f}% read")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--split", default="valid")
    parser.add_argument("--limit", type=int, default=None, help="first N images only")
    args = parser.parse_args()
    main(args.split, args.limit)
