"""Floor labels as buildings write them, on real photographs (issue 18, item 4).

For each kind of label the valid/ split of the elevator-panels photographs has (floors
under the ground, zero, letters with digits, G, L, M, parking, UG, three characters), the
default reader with the photograph's profile (its floors' labels) is asked for that label
on the first photographs that show it: no answer may be a wrong button, and at least one
must be the button. Skipped where the dataset is not on the machine.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import cv2
import pytest
import yaml

from robot_agent.vision.panel import PanelReader
from robot_agent.vision.panel_answer import read_panel
from robot_agent.vision.panel_profile import ReadingProfile

DATASET = Path(
    os.environ.get(
        "LABFLEET_PANEL_DATASET",
        Path(__file__).resolve().parents[3] / "shared" / "datasets" / "elevator-panels",
    )
)
FLOOR = re.compile(r"^(-?\d{1,3}[A-Z]?|[A-Z]{1,2}\d{0,2}[A-Z]?)$")
PHOTOS_PER_KIND = 4
KINDS = {
    "under the ground": ("-1", "-2"),
    "zero": ("0",),
    "letter and digit": ("B1", "B2"),
    "ground": ("G",),
    "lobby": ("L",),
    "mezzanine": ("M",),
    "parking": ("P1", "P2"),
    "German UG": ("UG",),
    "three characters": ("LG1", "LG2", "12A"),
}
# Kinds the reader does not find yet on these photographs (a known gap, docs/vision.md);
# strict, so that the test says when it does.
NOT_YET = {"three characters": "none of valid/'s three three-character labels is read"}


def photos_with(labels: tuple[str, ...]) -> list[tuple[Path, str, list]]:
    names = yaml.safe_load((DATASET / "data.yaml").read_text())["names"]
    found = []
    for label_file in sorted((DATASET / "valid" / "labels").glob("*.txt")):
        boxes = []
        for line in label_file.read_text().splitlines():
            c, cx, cy, w, h = line.split()
            boxes.append((names[int(c)], float(cx), float(cy), float(w), float(h)))
        present = [b[0] for b in boxes if b[0] in labels]
        if present:
            image = DATASET / "valid" / "images" / f"{label_file.stem}.jpg"
            found.append((image, present[0], boxes))
        if len(found) == PHOTOS_PER_KIND:
            break
    return found


@pytest.mark.skipif(not (DATASET / "valid").is_dir(), reason="elevator-panels dataset absent")
@pytest.mark.parametrize(
    "kind",
    [
        pytest.param(k, marks=pytest.mark.xfail(reason=NOT_YET[k], strict=True))
        if k in NOT_YET
        else k
        for k in KINDS
    ],
)
def test_each_kind_of_label_is_found_on_photographs_and_never_a_wrong_button(
    panel_reader: PanelReader, kind: str
) -> None:
    hits = 0
    photos = photos_with(KINDS[kind])
    assert photos, kind
    for image_path, label, boxes in photos:
        image = cv2.imread(str(image_path))
        h, w = image.shape[:2]
        floors = tuple(sorted({b[0] for b in boxes if FLOOR.match(b[0])}))
        got = read_panel(panel_reader, image, label, ReadingProfile(floors))
        if not got.found:
            assert got.reason
            continue
        u, v = got.match.center_px[0] / w, got.match.center_px[1] / h
        inside = {
            n for n, cx, cy, bw, bh in boxes if abs(u - cx) <= bw / 2 and abs(v - cy) <= bh / 2
        }
        assert inside <= {label} or label in inside, (image_path.name, label, inside)
        hits += label in inside
    assert hits >= 1, (kind, [p.name for p, _, _ in photos])
