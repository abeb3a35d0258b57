"""A floor nobody reads outright, given to the button most likely to show it
(likeliest_button), on hand-made panels.

Buttons are 20 px boxes; a column steps 40 px. A button "shows" a label with probability
p by three CTC time steps: blank, then the label's character at p (else blank), then
blank; so `probability_of` that label is exactly p, and of any other label 0.
"""

from __future__ import annotations

import numpy as np

from robot_agent.vision.likeliest_button import likeliest_button
from robot_agent.vision.ocr import ctc_greedy_decode
from robot_agent.vision.panel import PanelReader
from robot_agent.vision.settings import VisionSettings

CUT = 0.75
ALPHABET = ["blank", *"0123456789"]


def _button(y: float, shows: str = "", p: float = 0.0):
    """A button at height y whose crop shows the digit `shows` with probability p."""
    frames = np.zeros((1, 3, len(ALPHABET)))
    frames[0, :, 0] = 1.0
    if shows:
        frames[0, 1, ALPHABET.index(shows)] = p
        frames[0, 1, 0] = 1.0 - p
    (read,) = ctc_greedy_decode(frames, ALPHABET)
    return ((90.0, y - 10.0, 20.0, 20.0), read)


def _column(shown: list[tuple[str, float]]) -> list:
    """Buttons up a column (floor 1 at the bottom), one per (digit, probability)."""
    return [_button(400.0 - 40.0 * i, digit, p) for i, (digit, p) in enumerate(shown)]


def test_an_unread_button_that_stands_out_is_the_floor() -> None:
    # 7 reads as nothing (0.4 < 0.5), yet no other button shows a 7 at all.
    buttons = _column([("1", 0.9), ("2", 0.9), ("7", 0.4), ("3", 0.1)])
    assert buttons[2][1].text == ""
    assert likeliest_button(buttons, "7", CUT) == 2


def test_no_button_is_given_when_two_are_about_as_likely() -> None:
    buttons = _column([("1", 0.9), ("7", 0.4), ("7", 0.2)])
    assert likeliest_button(buttons, "7", CUT) is None
    # ten times the next one is enough
    buttons = _column([("1", 0.9), ("7", 0.4), ("7", 0.04)])
    assert likeliest_button(buttons, "7", CUT) == 1


def test_a_faint_button_alone_is_not_enough_unless_the_layout_places_it() -> None:
    # A 3 at 0.1, between read 2 and 4 (and 1 and 5): the layout places 3 there too.
    placed = _column([("1", 0.9), ("2", 0.9), ("3", 0.1), ("4", 0.9), ("5", 0.9)])
    assert likeliest_button(placed, "3", CUT) == 2
    # The same faint 3 where the layout places nothing: too unsure.
    alone = _column([("1", 0.9), ("2", 0.9), ("3", 0.1)])
    assert likeliest_button(alone, "3", CUT) is None


def test_a_button_the_layout_places_as_another_floor_is_not_taken() -> None:
    # 1 2 _ 4 5 with "6" faint on the gap: the layout says 3 there.
    buttons = _column([("1", 0.9), ("2", 0.9), ("6", 0.6), ("4", 0.9), ("5", 0.9)])
    assert likeliest_button(buttons, "6", CUT) is None


def test_confident_reads_and_taken_buttons_are_never_given() -> None:
    buttons = _column([("1", 0.9), ("7", 0.4)])
    assert likeliest_button(buttons, "1", CUT) is None  # read outright: not a search
    assert likeliest_button(buttons, "7", CUT, taken={1}) is None
    # A confident read of another label is not relabelled: "8" at 0.55 (cut 0.5), though
    # its crop shows "1" at 0.45 and no other button does.
    (box, read) = _button(400.0, "8", 0.55)
    read.frames[1, ALPHABET.index("1")], read.frames[1, 0] = 0.45, 0.0
    assert read.text == "8" and read.probability_of("1") == 0.45
    assert likeliest_button([(box, read)], "1", 0.5) is None
    assert likeliest_button([(box, read)], "1", 0.6) == 0  # unsure at that cut: a search


def test_face_answers_give_the_likeliest_button_unless_turned_off() -> None:
    image = np.full((480, 640, 3), 128, np.uint8)  # blank: the wide-crop check reads nothing
    buttons = _column([("1", 0.9), ("2", 0.9), ("7", 0.4)])
    reader = PanelReader(VisionSettings(floor_aliases={}))
    score, box, read = reader.face_answers(image, ["7"], min_score=CUT, buttons=buttons)["7"]
    assert box == buttons[2][0] and read.text == "7" and score == 0.4
    off = PanelReader(VisionSettings(floor_aliases={}, photo_label_probability=False))
    assert off.face_answers(image, ["7"], min_score=CUT, buttons=buttons)["7"] is None
