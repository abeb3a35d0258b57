"""Floor numbers a panel's layout implies for buttons whose own label was not read.

Floor numbers on a panel run in straight lines at even steps: along a row, up a column,
or in two interleaved columns (odd and even). So a button halfway between buttons read
`m` and `n` is floor `(m + n) / 2`, and likewise a third, a quarter or a fifth of the
way. Small or worn labels the recogniser cannot read (the annotators of the photographs
labelled them by the panel's order too) are placed this way, between confident reads.
The rules that keep a wrong floor out, measured on the held-out photographs
(docs/vision.md): two placements must agree on a button (one is enough where its own
unsure read says the same) and none disagree, a button whose own read is confident is
never relabelled, a floor already read is not placed, and a floor implied for two
buttons is implied for none. Nothing is placed beyond the outermost reads: there a
line of floors often ends in a door, alarm or call button.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Sequence

import numpy as np

from robot_agent.vision.button_detector import Box
from robot_agent.vision.labels import normalise_label
from robot_agent.vision.ocr import TextRead

FLOOR_NUMBER = re.compile(r"^\d{1,3}$")
PLACE_TOLERANCE = 0.3  # of the button's size: how near an implied place must be
MIN_VOTES = 2  # placements that must agree on a button with no read of its own
AGREE_SCORE = 0.3  # an unsure own read at least this confident counts as one placement
# Where between a read floor m (0) and a read floor n (1) floors are implied: every
# fraction i/j with j up to 5, i.e. up to four buttons between the two reads.
STEPS = tuple(sorted({i / j for j in range(2, 6) for i in range(1, j)}))


def implied_floors(buttons: Sequence[tuple[Box, TextRead]], min_score: float) -> dict[int, str]:
    """Index of a button in `buttons` -> the floor number its neighbours' reads imply.

    References are the reads of a floor number at `min_score` or more; only buttons
    without a confident read of their own get a floor, and never one already read.
    """
    votes = placement_votes(buttons, min_score)
    read = {int(t) for t in confident_reads(buttons, min_score).values() if FLOOR_NUMBER.match(t)}
    found: dict[int, int] = {}
    for k, counted in enumerate(votes):
        if len(counted) != 1:  # none, neighbours disagree, or a confident read of its own
            continue
        ((floor, count),) = counted.items()
        text, score = normalise_label(buttons[k][1].text), buttons[k][1].score
        own = text == str(floor) and score >= AGREE_SCORE
        if floor not in read and count >= (1 if own else MIN_VOTES):
            found[k] = floor
    per_floor = Counter(found.values())
    return {k: str(floor) for k, floor in found.items() if per_floor[floor] == 1}


def confident_reads(buttons: Sequence[tuple[Box, TextRead]], min_score: float) -> dict[int, str]:
    """Index -> normalised label of every button read at `min_score` or more."""
    texts = {i: normalise_label(read.text) for i, (_, read) in enumerate(buttons)}
    return {i: t for i, t in texts.items() if t and buttons[i][1].score >= min_score}


def placement_votes(
    buttons: Sequence[tuple[Box, TextRead]], min_score: float
) -> list[Counter[int]]:
    """For each button, floor -> how many pairs of confident floor-number reads imply
    that floor at its place (within `PLACE_TOLERANCE` of its size); empty for a button
    with a confident read of its own."""
    centres = np.array([(x + w / 2, y + h / 2) for (x, y, w, h), _ in buttons], np.float64)
    sizes = np.array([np.sqrt(max(w * h, 1.0)) for (_, _, w, h), _ in buttons])
    confident = confident_reads(buttons, min_score)
    known = {i: int(t) for i, t in confident.items() if FLOOR_NUMBER.match(t)}
    votes: list[Counter[int]] = [Counter() for _ in buttons]
    places, floors = _placements(centres, known)
    if not len(places):
        return votes
    for k in range(len(buttons)):
        if k not in confident:
            near = np.linalg.norm(places - centres[k], axis=1) < PLACE_TOLERANCE * sizes[k]
            votes[k] = Counter(floors[near].tolist())
    return votes


def _placements(centres: np.ndarray, known: dict[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Every place a pair of known floors implies, and the floor there: at each of
    `STEPS` of the way between them, where the floor there is a whole number."""
    index = np.array(list(known), np.int64)
    number = np.array(list(known.values()), np.int64)
    first, second = np.triu_indices(len(index), 1)
    differ = number[first] != number[second]
    first, second = first[differ], second[differ]
    a, b = centres[index[first]], centres[index[second]]
    m, n = number[first], number[second]
    places, floors = [], []
    for t in STEPS:
        floor = m + t * (n - m)
        whole = np.abs(floor - np.round(floor)) < 1e-9
        places.append((a + t * (b - a))[whole])
        floors.append(np.round(floor[whole]).astype(np.int64))
    return np.concatenate(places).reshape(-1, 2), np.concatenate(floors)
