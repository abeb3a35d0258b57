"""What the recogniser reads on the dataset's own button boxes: a ceiling for any proposer.

Each labelled floor button's box (elevator-panels), its middle (a quarter cut from each
side, as `button_faces.face_crop` cuts it) and the whole box, in both polarities. A button
counts as readable when one of the crops reads as its label. No proposal can beat this.
"""

from __future__ import annotations

import argparse

import cv2
from vision_photos import FLOOR, load_split

from robot_agent.vision.labels import normalise_label
from robot_agent.vision.ocr import OcrEngine

MARGINS = (0.0, 0.25)


def main(split: str = "valid", limit: int | None = None) -> None:
    engine = OcrEngine()
    engine.warm_up()
    buttons = 0
    readable = {"any": 0, **{f"margin {m}": 0 for m in MARGINS}}
    for path, boxes in load_split(split, limit):
        gray = cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2GRAY)
        height, width = gray.shape
        for name, x0, y0, x1, y1 in boxes:
            if not FLOOR.match(name):
                continue
            buttons += 1
            crops, keys = [], []
            for margin in MARGINS:
                dx, dy = margin * (x1 - x0), margin * (y1 - y0)
                crop = gray[
                    max(0, int((y0 + dy) * height)) : int((y1 - dy) * height) + 1,
                    max(0, int((x0 + dx) * width)) : int((x1 - dx) * width) + 1,
                ]
                if crop.size == 0:
                    continue
                crop = cv2.normalize(crop, None, 0, 255, cv2.NORM_MINMAX)
                crops += [crop, 255 - crop]
                keys += [f"margin {margin}"] * 2
            hits = {
                k
                for k, r in zip(keys, engine.read(crops), strict=True)
                if normalise_label(r.text) == name
            }
            for key in hits:
                readable[key] += 1
            readable["any"] += bool(hits)
    print(f"recogniser on the labelled boxes: {split}/, {buttons} floor buttons")
    for key, count in readable.items():
        print(f"{key:12}{100 * count / buttons:7.1f}% readable")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--split", default="valid")
    parser.add_argument("--limit", type=int, default=None, help="first N images only")
    args = parser.parse_args()
    main(args.split, args.limit)
