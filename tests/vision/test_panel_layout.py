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
    # 1 2 _ 4 5: halfway between 2 and 4, and between 1 and 5; a third of the way from 2
    # to 5, two thirds from 1 to 4.
    buttons = _column([("1", 0.9), ("2", 0.9), ("", 0.0), ("4", 0.9), ("5", 0.9)])
    assert implied_floors(buttons, CUT) == {2: "3"}


def test_reads_up_to_four_buttons_apart_place_the_floors_between() -> None:
    # 1 _ _ 4 _ 6: 2 is a third from 1 to 4 and a fifth from 1 to 6; 3 two thirds and
    # two fifths; 5 halfway from 4 to 6 and four fifths from 1 to 6.
    reads = [("1", 0.9), ("", 0.0), ("", 0.0), ("4", 0.9), ("", 0.0), ("6", 0.9)]
    assert implied_floors(_column(reads), CUT) == {1: "2", 2: "3", 4: "5"}


def test_nothing_is_placed_beyond_the_outermost_reads() -> None:
    # Below floor 1 or above the last read floor a line often ends in a door button.
    assert implied_floors(_column([("", 0.0), ("1", 0.9), ("2", 0.9), ("3", 0.9)]), CUT) == {}
    assert implied_floors(_column([("1", 0.9), ("2", 0.9), ("3", 0.9), ("", 0.0)]), CUT) == {}
    assert implied_floors([], CUT) == {}


def test_one_placement_alone_is_not_enough_unless_the_own_read_agrees() -> None:
    # 1 _ 3: only the midpoint of (1, 3) says 2.
    assert implied_floors(_column([("1", 0.9), ("", 0.0), ("3", 0.9)]), CUT) == {}
    # An unsure read of "2" on that button is the second vote.
    assert implied_floors(_column([("1", 0.9), ("2", 0.4), ("3", 0.9)]), CUT) == {1: "2"}
    # Below AGREE_SCORE it does not count.
    assert implied_floors(_column([("1", 0.9), ("2", 0.2), ("3", 0.9)]), CUT) == {}


def test_a_confident_read_is_never_relabelled() -> None:
    for own in ("8", "L"):
        buttons = _column([("1", 0.9), ("2", 0.9), (own, 0.9), ("4", 0.9), ("5", 0.9)])
        assert implied_floors(buttons, CUT) == {}


def test_neighbours_that_disagree_place_nothing() -> None:
    # A skipped number (1 2 _ 5 6): no pair puts a whole floor on the gap.
    buttons = _column([("1", 0.9), ("2", 0.9), ("", 0.0), ("5", 0.9), ("6", 0.9)])
    assert implied_floors(buttons, CUT) == {}
    # 1 2 _ 4 5 up the column says 3, the row 20 21 _ 23 through it says 22: each line
    # agrees with itself, the two disagree.
    buttons = _column([("1", 0.9), ("2", 0.9), ("", 0.0), ("4", 0.9), ("5", 0.9)])
    y = buttons[2][0][1] + 10.0
    buttons += [_button(-20.0, y, "20", 0.9), _button(40.0, y, "21", 0.9)]
    buttons += [_button(160.0, y, "23", 0.9)]
    assert implied_floors(buttons, CUT) == {}


def test_a_floor_already_read_elsewhere_is_not_placed_again() -> None:
    buttons = _column([("1", 0.9), ("2", 0.9), ("", 0.0), ("4", 0.9), ("5", 0.9)])
    buttons.append(_button(300.0, 100.0, "3", 0.95))  # 3 read on another button
    assert implied_floors(buttons, CUT) == {}


def test_a_floor_implied_for_two_buttons_is_placed_on_neither() -> None:
    # Two panels in one photograph, 3 unread on both: which one is meant is unknown.
    reads = [("1", 0.9), ("2", 0.9), ("", 0.0), ("4", 0.9), ("5", 0.9)]
    assert implied_floors(_column(reads, x=100.0) + _column(reads, x=400.0), CUT) == {}


def test_two_interleaved_columns() -> None:
    # Odd floors on the left, even on the right, 1 and 2 at the bottom; 5 and 6 unread.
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


def test_the_layout_step_can_be_turned_off() -> None:
    reader = PanelReader(VisionSettings(floor_aliases={}, photo_layout=False))
    image = np.full((480, 640, 3), 128, np.uint8)
    buttons = _column([("1", 0.9), ("2", 0.9), ("", 0.0), ("4", 0.9), ("5", 0.9)])
    assert reader.face_answers(image, ["3"], min_score=CUT, buttons=buttons)["3"] is None
