"""Floor numbers placed by a panel's layout (panel_layout.implied_floors), on hand-made panels.

Buttons are 20 px boxes; a column steps 40 px. Reads at 0.9 are confident (cut 0.75).
"""

from __future__ import annotations

import numpy as np

from robot_agent.vision.ocr import TextRead
from robot_agent.vision.panel import PanelReader
from robot_agent.vision.panel_layout import implied_floors
from robot_agent.vision.settings import VisionSettings

CUT = 0.75


def _button(x: float, y: float, text: str = "", score: float = 0.0):
    return ((x - 10.0, y - 10.0, 20.0, 20.0), TextRead(text, score))


def _column(reads: list[tuple[str, float]], x: float = 100.0) -> list:
    """Buttons up a column (floor 1 at the bottom), one per (text, score)."""
    return [_button(x, 400.0 - 40.0 * i, text, score) for i, (text, score) in enumerate(reads)]


def test_a_button_between_read_floors_is_the_floor_between() -> None:
    # 1 2 _ 4 5: midpoints of (2, 4) and (1, 5), and steps beyond (1, 2) and (5, 4) all say 3.
    buttons = _column([("1", 0.9), ("2", 0.9), ("", 0.0), ("4", 0.9), ("5", 0.9)])
    assert implied_floors(buttons, CUT) == {2: "3"}


def test_thirds_of_the_way_and_a_placed_floor_placing_the_next(monkeypatch) -> None:
    # 1 _ _ 4 5: 3 is two thirds from 1 to 4 and a step beyond (5, 4); 2 is a third from
    # 1 to 4, its second placement (the midpoint of 1 and 3) comes once 3 is placed.
    buttons = _column([("1", 0.9), ("", 0.0), ("", 0.0), ("4", 0.9), ("5", 0.9)])
    assert implied_floors(buttons, CUT) == {1: "2", 2: "3"}
    monkeypatch.setattr("robot_agent.vision.panel_layout.ROUNDS", 1)
    assert implied_floors(buttons, CUT) == {2: "3"}


def test_one_placement_alone_is_not_enough_unless_the_own_read_agrees() -> None:
    # 1 2 _: only the step beyond (1, 2) says 3.
    assert implied_floors(_column([("1", 0.9), ("2", 0.9), ("", 0.0)]), CUT) == {}
    # An unsure read of "3" on that button is the second vote.
    assert implied_floors(_column([("1", 0.9), ("2", 0.9), ("3", 0.4)]), CUT) == {2: "3"}
    # Below AGREE_SCORE it does not count.
    assert implied_floors(_column([("1", 0.9), ("2", 0.9), ("3", 0.2)]), CUT) == {}


def test_a_confident_read_is_never_relabelled() -> None:
    for own in ("8", "L"):
        buttons = _column([("1", 0.9), ("2", 0.9), (own, 0.9), ("4", 0.9), ("5", 0.9)])
        assert implied_floors(buttons, CUT) == {}


def test_neighbours_that_disagree_place_nothing() -> None:
    # 1 2 _ 5 6: (1, 2) says 3 there, (6, 5) says 4, the midpoint of (2, 5) is no floor.
    buttons = _column([("1", 0.9), ("2", 0.9), ("", 0.0), ("5", 0.9), ("6", 0.9)])
    assert implied_floors(buttons, CUT) == {}
    # 1 2 _ 4 5 up the column says 3, the row 20 21 _ 23 through it says 22: both agree
    # with themselves, they disagree with each other.
    buttons = _column([("1", 0.9), ("2", 0.9), ("", 0.0), ("4", 0.9), ("5", 0.9)])
    y = buttons[2][0][1] + 10.0
    buttons += [_button(-20.0, y, "20", 0.9), _button(40.0, y, "21", 0.9)]
    buttons += [_button(160.0, y, "23", 0.9)]
    assert implied_floors(buttons, CUT) == {}


def test_a_floor_already_read_elsewhere_is_not_placed_again() -> None:
    buttons = _column([("1", 0.9), ("2", 0.9), ("", 0.0), ("4", 0.9), ("5", 0.9)])
    buttons.append(_button(300.0, 100.0, "3", 0.95))  # 3 read on another button
    assert implied_floors(buttons, CUT) == {}


def test_two_interleaved_columns() -> None:
    # Odd floors on the left, even on the right, 1 and 2 at the bottom; 5 and 6 unread.
    # 5: midpoint of (3, 7) and a step beyond (1, 3); 6: midpoint of (4, 8), beyond (2, 4).
    left = _column([("1", 0.9), ("3", 0.9), ("", 0.0), ("7", 0.9)], x=100.0)
    right = _column([("2", 0.9), ("4", 0.9), ("", 0.0), ("8", 0.9)], x=160.0)
    assert implied_floors(left + right, CUT) == {2: "5", 6: "6"}


def test_face_answers_use_a_placed_floor_and_prefer_a_read() -> None:
    reader = PanelReader(VisionSettings(floor_aliases={}))
    image = np.full((480, 640, 3), 128, np.uint8)  # blank: the wide-crop check reads nothing
    buttons = _column([("1", 0.9), ("2", 0.9), ("", 0.0), ("4", 0.9), ("5", 0.9)])
    answers = reader.face_answers(image, ["3", "4", "9"], min_score=CUT, buttons=buttons)
    score, box, read = answers["3"]
    assert box == buttons[2][0] and read.text == "3" and score == CUT
    assert answers["4"][1] == buttons[3][0] and answers["4"][0] == 0.9
    assert answers["9"] is None
