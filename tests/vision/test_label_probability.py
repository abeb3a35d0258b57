"""P(label | crop) from the recogniser's CTC output (TextRead.probability_of), by hand."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from robot_agent.vision.ocr import ctc_greedy_decode, ctc_label_probability

ALPHABET = ["blank", "1", "2"]


def _collapse(path: tuple[int, ...]) -> tuple[int, ...]:
    """CTC's many-to-one map: merge repeats, then drop blanks."""
    merged = [k for i, k in enumerate(path) if i == 0 or k != path[i - 1]]
    return tuple(k for k in merged if k != 0)


def test_one_character_over_two_steps_sums_its_three_alignments() -> None:
    frames = np.array([[0.2, 0.7, 0.1], [0.5, 0.4, 0.1]])
    # "1" = (1, 1), (1, blank) or (blank, 1): .7 * .4 + .7 * .5 + .2 * .4
    assert ctc_label_probability(frames, [1]) == pytest.approx(0.71)
    # "12" has one alignment in two steps: .7 * .1
    assert ctc_label_probability(frames, [1, 2]) == pytest.approx(0.07)
    # "11" needs a blank between its characters: impossible in two steps
    assert ctc_label_probability(frames, [1, 1]) == 0.0


@pytest.mark.parametrize("label", [[1], [2], [1, 2], [1, 1], [2, 1, 2], [1, 1, 2]])
def test_the_forward_sum_equals_the_sum_over_every_path(label: list[int]) -> None:
    frames = np.random.default_rng(7).dirichlet(np.ones(3), size=5)
    brute = sum(
        float(np.prod(frames[np.arange(5), path]))
        for path in itertools.product(range(3), repeat=5)
        if _collapse(path) == tuple(label)
    )
    assert ctc_label_probability(frames, label) == pytest.approx(brute)


def test_a_read_asks_its_frames_for_any_label() -> None:
    # Step 1 shows "2" at 0.45: the greedy read is empty, yet "2" has probability 0.45.
    frames = np.array([[[1.0, 0.0, 0.0], [0.55, 0.0, 0.45], [1.0, 0.0, 0.0]]])
    (read,) = ctc_greedy_decode(frames, ALPHABET)
    assert read.text == "" and read.score == 0.0
    assert read.probability_of("2") == pytest.approx(0.45)
    assert read.probability_of("1") == 0.0
    assert read.probability_of("3") == 0.0  # not in the alphabet
    assert read.probability_of("") == 0.0
