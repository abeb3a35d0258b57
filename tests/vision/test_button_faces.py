"""Button faces in photographs (labels on the buttons, any button shape)."""

from __future__ import annotations

import cv2
import numpy as np

from robot_agent.vision.button_faces import box_iou, face_crop, find_button_faces
from robot_agent.vision.panel import PanelReader
from robot_agent.vision.render import render_panel_frame


def _panel_photo() -> tuple[np.ndarray, dict[str, tuple[int, int, int, int]]]:
    """A grey plate with a round, a square and a rounded-square button, labelled on the face."""
    image = np.full((416, 416, 3), 150, np.uint8)
    buttons = {"2": (60, 150, 70, 70), "5": (170, 150, 70, 70), "B1": (280, 150, 70, 70)}
    cv2.circle(image, (95, 185), 35, (40, 40, 40), -1)
    cv2.rectangle(image, (170, 150), (240, 220), (225, 225, 225), -1)
    cv2.rectangle(image, (280, 150), (350, 220), (40, 40, 40), -1)
    cv2.putText(image, "2", (82, 200), cv2.FONT_HERSHEY_SIMPLEX, 1.1, (235,) * 3, 3)
    cv2.putText(image, "5", (192, 200), cv2.FONT_HERSHEY_SIMPLEX, 1.1, (30,) * 3, 3)
    cv2.putText(image, "B1", (290, 198), cv2.FONT_HERSHEY_SIMPLEX, 0.9, (235,) * 3, 3)
    return image, buttons


def test_every_button_shape_is_proposed() -> None:
    image, buttons = _panel_photo()
    faces = find_button_faces(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY))
    for label, box in buttons.items():
        assert max(box_iou(box, face) for face in faces) > 0.5, label


def test_face_crop_turns_light_text_on_a_dark_face_into_dark_text() -> None:
    face = np.full((60, 60), 30, np.uint8)
    cv2.putText(face, "3", (18, 45), cv2.FONT_HERSHEY_SIMPLEX, 1.2, 230, 3)
    crop = face_crop(face, (0, 0, 60, 60))
    assert np.median(crop) > 200  # the ground is light now, the stroke dark


def test_faces_layout_finds_the_floor_on_a_photo_like_panel(panel_reader: PanelReader) -> None:
    image, buttons = _panel_photo()
    for label, (x, y, w, h) in buttons.items():
        match = panel_reader.find_floor_button(image, label, layout="faces")
        assert match is not None, label
        u, v = match.center_px
        assert x <= u <= x + w and y <= v <= y + h, label
    assert panel_reader.find_floor_button(image, "7", layout="faces") is None


def test_faces_layout_on_a_rendered_panel_with_labels_on_the_buttons(
    panel_reader: PanelReader,
) -> None:
    image, _, truth = render_panel_frame(
        13, ["1", "2", "3", "4"], label_position="on", distance_m=0.45, lighting="normal"
    )
    for floor in ["1", "2", "3", "4"]:
        match = panel_reader.find_floor_button(image, floor, layout="faces")
        assert match is not None, floor
        x, y, w, h = truth.button(floor).bbox
        assert x <= match.center_px[0] <= x + w and y <= match.center_px[1] <= y + h, floor


def test_one_look_answers_several_floors(panel_reader: PanelReader) -> None:
    image, buttons = _panel_photo()
    answers = panel_reader.face_answers(image, [*buttons, "7"])
    assert answers["7"] is None
    for label, (x, y, w, h) in buttons.items():
        found = answers[label]
        assert found is not None, label
        bx, by, bw, bh = found[1]
        assert x <= bx + bw / 2 <= x + w and y <= by + bh / 2 <= y + h, label
