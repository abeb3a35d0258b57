"""Closed-vocabulary scoring: the CTC output scored over a panel's labels in one pass."""

from __future__ import annotations

import numpy as np

from robot_agent.vision.ocr import TextRead, ctc_label_probability
from robot_agent.vision.vocabulary import ctc_label_probabilities, score_reads

ALPHABET = ("blank", "0", "1", "2", "-", "E", "G", "O")


def frames_for(path: str, sharp: float = 0.9) -> np.ndarray:
    """(T, C) probabilities whose best path spells `path` ("_" is the blank)."""
    columns = {ch: i for i, ch in enumerate(ALPHABET)}
    out = np.full((len(path), len(ALPHABET)), (1 - sharp) / (len(ALPHABET) - 1))
    for t, ch in enumerate(path):
        out[t, 0 if ch == "_" else columns[ch]] = sharp
    return out


def test_one_pass_equals_the_forward_sum_of_each_label() -> None:
    rng = np.random.default_rng(3)
    frames = rng.random((4, 10, 6))
    frames /= frames.sum(axis=2, keepdims=True)
    labels = [[1], [1, 1], [2, 3, 2], [], [4, 5, 4, 5]]
    got = ctc_label_probabilities(frames, labels)
    for n in range(4):
        for k, label in enumerate(labels):
            want = ctc_label_probability(frames[n], label) if label else np.prod(frames[n, :, 0])
            assert np.isclose(got[n, k], want, rtol=1e-10, atol=0)


def test_minus_one_is_told_from_one() -> None:
    reads = [
        TextRead("-1", 0.9, frames_for("_-_1_"), ALPHABET),
        TextRead("1", 0.9, frames_for("__1__"), ALPHABET),
    ]
    scores = score_reads(reads, ["-1", "0", "1", "2"])
    assert scores.best(0)[0] == "-1" and scores.best(1)[0] == "1"
    assert scores.best(0)[1] > 0.8 and scores.best(1)[1] > 0.8


def test_a_read_of_another_label_or_of_nothing_keeps_every_posterior_low() -> None:
    reads = [
        TextRead("EG", 0.9, frames_for("_E_G_"), ALPHABET),  # not on this panel
        TextRead("", 0.0, frames_for("_____"), ALPHABET),  # a door button: no text
    ]
    scores = score_reads(reads, ["0", "1", "2"])
    assert scores.posterior.max() < 0.2


def test_letter_o_counts_as_zero_unless_the_panel_has_an_o() -> None:
    read = TextRead("O", 0.9, frames_for("__O__"), ALPHABET)
    label, posterior = score_reads([read], ["0", "1"]).best(0)
    assert label == "0" and posterior > 0.8
    # A panel that has both "O" and "0" keeps them apart.
    both = score_reads([read], ["0", "O"])
    assert both.best(0)[0] == "O"


def test_reads_without_frames_score_zero() -> None:
    scores = score_reads([TextRead("1", 1.0)], ["1"])
    assert scores.probability[0, 0] == 0.0 and scores.posterior[0, 0] == 0.0
