"""Closed-vocabulary reading: the recogniser's CTC output scored over a panel's labels.

A cabin panel holds a known, short list of labels (the elevator's panel profile). Instead
of the free-text greedy read, each crop's output is scored for every label of that list at
once: P(label | crop) summed over all CTC alignments (the forward algorithm), for N crops
and L labels in one numpy pass over the time steps. The empty label (a crop with no text:
a door or alarm button, a display) and the crop's own greedy read, where it names no label
of the list, compete with the labels, so a crop that shows "7" is not forced onto "1".
The result is a posterior over {labels, no text, something else} per crop (3.4.2: "the
extracted text is compared with the destination label").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from robot_agent.vision.labels import normalise_label
from robot_agent.vision.ocr import TextRead

# Letters a recogniser gives for a digit; folded into that digit when no label of the
# vocabulary holds the letter ("O" read on a "0" button of a German panel).
CONFUSABLE = {"O": "0", "I": "1"}


@dataclass(frozen=True)
class VocabularyScores:
    """Per crop (rows) and label (columns): P(label | crop) and its posterior."""

    labels: tuple[str, ...]
    probability: np.ndarray  # (N, L)
    posterior: np.ndarray  # (N, L): probability / (sum over labels + no text + other read)

    def best(self, crop: int) -> tuple[str, float] | None:
        """The label crop `crop` most likely shows and its posterior (None: no labels)."""
        if not self.labels:
            return None
        k = int(np.argmax(self.posterior[crop]))
        return self.labels[k], float(self.posterior[crop, k])


def ctc_label_probabilities(frames: np.ndarray, labels: Sequence[Sequence[int]]) -> np.ndarray:
    """P(label | frames) for a (N, T, C) batch and L labels (column indices): an (N, L) array.

    The CTC forward sum for every crop and label together: each label's states are its
    characters with a blank before, between and after them (padded to the longest label;
    padding states never carry mass); a path stays, moves on by one, or skips a blank
    between two different characters. One loop over the T time steps, vectorised over
    crops, labels and states. An empty label is the all-blank path.
    """
    n, steps, _ = frames.shape
    count = len(labels)
    if n == 0 or count == 0:
        return np.zeros((n, count))
    longest = max((len(label) for label in labels), default=0)
    width = 2 * longest + 1
    states = np.zeros((count, width), np.int64)  # blank (column 0) by default
    valid = np.zeros((count, width), bool)
    skip = np.zeros((count, width), bool)
    ends = np.zeros(count, np.int64)
    for k, label in enumerate(labels):
        states[k, 1 : 2 * len(label) : 2] = label
        valid[k, : 2 * len(label) + 1] = True
        ends[k] = 2 * len(label)
        for j in range(1, len(label)):  # character j's state may be reached from j - 1's
            skip[k, 2 * j + 1] = label[j] != label[j - 1]
    first = np.zeros((count, width), bool)
    first[:, 0] = True
    first[:, 1] = ends > 0
    probs = frames.astype(np.float64)
    alpha = np.where(first, probs[:, 0][:, states], 0.0)  # (N, L, K)
    for t in range(1, steps):
        moved = alpha.copy()
        moved[:, :, 1:] += alpha[:, :, :-1]
        moved[:, :, 2:] += np.where(skip[:, 2:], alpha[:, :, :-2], 0.0)
        alpha = np.where(valid, moved * probs[:, t][:, states], 0.0)
    rows = np.arange(count)
    last = alpha[:, rows, ends]
    before = np.where(ends > 0, alpha[:, rows, np.maximum(ends - 1, 0)], 0.0)
    return last + before


def _folded(frames: np.ndarray, alphabet: Sequence[str], keep: set[str]) -> tuple[np.ndarray, dict]:
    """Frames with columns of the same normalised character summed (lower into upper case,
    and `CONFUSABLE` letters into their digit unless `keep` holds them); and the index of
    each normalised character in the folded columns (the blank stays column 0)."""
    target: list[int] = [0]
    index: dict[str, int] = {}
    for ch in alphabet[1:]:
        key = normalise_label(ch)
        if key in CONFUSABLE and key not in keep:
            key = CONFUSABLE[key]
        if key not in index:
            index[key] = len(index) + 1
        target.append(index[key])
    fold = np.zeros((len(alphabet), len(index) + 1))
    fold[np.arange(len(alphabet)), target] = 1.0
    return frames @ fold, index


def score_reads(reads: Sequence[TextRead], labels: Sequence[str]) -> VocabularyScores:
    """Score every read over `labels` (normalised; a label with characters outside the
    recogniser's alphabet gets probability 0). Reads without frames score 0 everywhere.

    The posterior divides by the sum over the labels, the empty label and the read's own
    greedy text where that is none of them, so a confident read of another label, or of
    nothing, keeps every label's posterior low.
    """
    wanted = tuple(normalise_label(label) for label in labels)
    probability = np.zeros((len(reads), len(wanted)))
    posterior = np.zeros((len(reads), len(wanted)))
    keep = {ch for label in wanted for ch in label}
    groups: dict[tuple[int, tuple[str, ...]], list[int]] = {}
    for i, read in enumerate(reads):
        if read.frames is not None and read.alphabet:
            groups.setdefault((read.frames.shape[0], read.alphabet), []).append(i)
    for (_, alphabet), members in groups.items():
        frames, index = _folded(np.stack([reads[i].frames for i in members]), alphabet, keep)
        encoded = [[index.get(ch, -1) for ch in label] for label in wanted]
        known = [all(c >= 0 for c in label) for label in encoded]
        encoded = [label if ok else [] for label, ok in zip(encoded, known, strict=True)]
        # One pass for the labels, the empty label, and each crop's own greedy text.
        others = sorted({_fold_text(reads[i].text, keep) for i in members} - set(wanted))
        others = [o for o in others if o and all(ch in index for ch in o)]
        columns = [*encoded, [], *([index[ch] for ch in o] for o in others)]
        p = ctc_label_probabilities(frames, columns)
        p_labels = np.where(np.array(known), p[:, : len(wanted)], 0.0)
        total = p_labels.sum(axis=1) + p[:, len(wanted)]
        for row, i in enumerate(members):
            own = _fold_text(reads[i].text, keep)
            if own in others:
                total[row] += p[row, len(wanted) + 1 + others.index(own)]
        probability[members] = p_labels
        posterior[members] = p_labels / np.maximum(total, 1e-300)[:, None]
    return VocabularyScores(wanted, probability, posterior)


def _fold_text(text: str, keep: set[str]) -> str:
    """A greedy read normalised and folded as `_folded` folds the frames' columns."""
    out = []
    for ch in normalise_label(text):
        out.append(CONFUSABLE[ch] if ch in CONFUSABLE and ch not in keep else ch)
    return "".join(out)
