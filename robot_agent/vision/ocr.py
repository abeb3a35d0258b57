"""The OCR engine: rapidocr's bundled ONNX models, loaded once, run on candidate crops.

Only the recogniser runs per candidate (3.4.2: "each extracted candidate passes to OCR"),
batched, on crops resized to the model's 48 px height and kept narrow, and its output is
decoded over the characters a floor label can hold, so that a Chinese glyph or a symbol
never wins over a digit. The text detector is loaded only if a caller asks for it.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from robot_agent.vision.onnx_session import open_session

REC_HEIGHT = 48
# Characters a floor label may contain (upper case after normalisation).
LABEL_CHARACTERS = "0123456789ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz-"


@dataclass(frozen=True)
class TextRead:
    """What the recogniser read in one crop and its confidence (mean character probability).

    A read decoded from the recogniser's output keeps that output (`frames`: per time step
    the probabilities of `alphabet`, the CTC blank first), so that `probability_of` can
    ask how likely the crop shows any other label.
    """

    text: str
    score: float
    frames: np.ndarray | None = field(default=None, compare=False, repr=False)
    alphabet: tuple[str, ...] = field(default=(), compare=False, repr=False)

    def probability_of(self, label: str) -> float:
        """P(label | crop) under CTC: the sum over every alignment of `label`'s characters
        with the time steps (repeats and blanks between them). 0.0 without frames, for an
        empty label, or for a character outside the alphabet."""
        if self.frames is None or not label:
            return 0.0
        index = {ch: i for i, ch in enumerate(self.alphabet) if i}
        if any(ch not in index for ch in label):
            return 0.0
        return ctc_label_probability(self.frames, [index[ch] for ch in label])


def ctc_label_probability(frames: np.ndarray, label: list[int]) -> float:
    """The CTC forward sum: P(label | frames) for (T, C) probabilities, column 0 the blank.

    States are the label with a blank before, between and after its characters; a path
    stays, moves on by one, or skips a blank between two different characters.
    """
    states = np.zeros(2 * len(label) + 1, np.int64)
    states[1::2] = label
    # Skipping the blank before state s is allowed when s is a character unlike s - 2's.
    skip = np.zeros(len(states), bool)
    skip[3::2] = states[3::2] != states[1:-2:2]
    alpha = np.zeros(len(states))
    alpha[:2] = frames[0, states[:2]]
    for step in frames[1:]:
        moved = alpha.copy()
        moved[1:] += alpha[:-1]
        moved[2:] += np.where(skip[2:], alpha[:-2], 0.0)
        alpha = moved * step[states]
    return float(alpha[-1] + alpha[-2])


def recogniser_input(crop: np.ndarray, width: int, stretch: float = 1.0) -> np.ndarray:
    """One crop (BGR or grey) as the recogniser's (3, 48, width) input, padded on the right.

    `stretch` widens the crop by that factor (the recogniser's convention, see `OcrEngine`).
    """
    resized_w = min(width, max(8, _stretched_width(crop, stretch)))
    if crop.ndim == 2:
        crop = cv2.cvtColor(crop, cv2.COLOR_GRAY2BGR)
    resized = cv2.resize(crop, (resized_w, REC_HEIGHT), interpolation=cv2.INTER_LINEAR)
    # rapidocr's normalisation: (x / 255 - 0.5) / 0.5, zero padding on the right.
    out = np.zeros((3, REC_HEIGHT, width), np.float32)
    out[:, :, :resized_w] = resized.transpose(2, 0, 1).astype(np.float32) / 127.5 - 1.0
    return out


def recogniser_width(crop: np.ndarray, max_width: int, stretch: float = 1.0) -> int:
    """The input width a crop is read at: its aspect ratio times `stretch` (at least square,
    at most max_width), rounded up to a multiple of 16 so that batches share a few ONNX
    shapes."""
    width = min(max_width, max(REC_HEIGHT, _stretched_width(crop, stretch)))
    return -(-width // 16) * 16


def _stretched_width(crop: np.ndarray, stretch: float) -> int:
    """The crop's width at the recogniser's 48 px height, its aspect ratio times `stretch`."""
    h, w = crop.shape[:2]
    return round(stretch * REC_HEIGHT * w / max(h, 1))


def ctc_greedy_decode(probs: np.ndarray, characters: list[str]) -> list[TextRead]:
    """Greedy CTC decoding of (N, T, C) probabilities; column 0 is the blank.

    The score is the mean probability of the characters kept; each read keeps its frames.
    """
    alphabet = tuple(characters)
    reads = []
    for frames, sequence, confidence in zip(
        probs, probs.argmax(axis=2), probs.max(axis=2), strict=True
    ):
        chars: list[str] = []
        scores: list[float] = []
        previous = -1
        for k, p in zip(sequence, confidence, strict=True):
            if k != previous and k != 0:
                chars.append(characters[int(k)])
                scores.append(float(p))
            previous = k
        score = float(np.mean(scores)) if scores else 0.0
        reads.append(TextRead("".join(chars), score, frames, alphabet))
    return reads


class OcrEngine:
    """rapidocr's recogniser (and, on demand, its detector), loaded lazily and thread-safely.

    One engine per process is enough: share it (see `shared_engine`). The models ship in
    the rapidocr wheel, so nothing is downloaded. With `model`, the recogniser is that
    ONNX file instead (same input and output form; its characters in the file's
    `character` metadata, one per line), e.g. the one fine-tuned on panel photographs.
    Such a file may also say how it reads crops: metadata `stretch` (crops widened by
    that factor, as it was trained) and `max_width` (its widest input).
    """

    def __init__(
        self, max_width: int = 128, batch_size: int = 32, model: Path | None = None
    ) -> None:
        self.model = model
        self._lock = threading.Lock()
        self._run_lock = threading.Lock()
        self._ocr = None
        self._rec_session = None
        self._allowed: np.ndarray | None = None
        self._label_characters: list[str] = []  # column i of the restricted output
        self.max_width = max_width
        self.stretch = 1.0
        self.batch_size = batch_size

    def _load(self) -> None:
        if self._rec_session is not None:
            return
        with self._lock:
            if self._rec_session is not None:
                return
            if self.model is None:
                from rapidocr import RapidOCR  # heavy import (~0.8 s), only when it is needed

                self._ocr = RapidOCR(params={"Global.log_level": "error"})
                recogniser = self._ocr._load_rec_model()  # rapidocr's lazy loader (thread-safe)
                characters = list(recogniser.postprocess_op.character)
                session = recogniser.session
            else:
                characters, session, form = _load_recogniser(self.model)
                self.stretch = form.get("stretch", self.stretch)
                self.max_width = int(form.get("max_width", self.max_width))
            allowed = [0] + [i for i, ch in enumerate(characters) if ch in LABEL_CHARACTERS]
            self._allowed = np.array(allowed, dtype=np.int64)
            self._label_characters = [characters[i] for i in allowed]
            self._rec_session = session

    def warm_up(self) -> None:
        """Load the models now (else the first call pays ~1 s)."""
        self._load()
        self.read([np.full((REC_HEIGHT, REC_HEIGHT, 3), 255, np.uint8)])

    def read(self, crops: list[np.ndarray]) -> list[TextRead]:
        """The label text read in each crop (BGR or grayscale), in order."""
        if not crops:
            return []
        self._load()
        assert self._rec_session is not None and self._allowed is not None
        # Crops batch only with crops of their own input width, as in training: a crop
        # padded far beyond its width reads worse (about 1 % fewer floor buttons).
        groups: dict[int, list[int]] = {}
        for i, crop in enumerate(crops):
            width = recogniser_width(crop, self.max_width, self.stretch)
            groups.setdefault(width, []).append(i)
        results: list[TextRead | None] = [None] * len(crops)
        for width, members in sorted(groups.items()):
            for start in range(0, len(members), self.batch_size):
                chunk = members[start : start + self.batch_size]
                batch = np.stack([recogniser_input(crops[i], width, self.stretch) for i in chunk])
                with self._run_lock:
                    probs = self._rec_session(batch)
                for i, read in zip(chunk, self._decode(probs), strict=True):
                    results[i] = read
        return [r for r in results if r is not None]

    def _decode(self, probs: np.ndarray) -> list[TextRead]:
        """Greedy CTC decoding restricted to label characters."""
        assert self._allowed is not None
        return ctc_greedy_decode(probs[:, :, self._allowed], self._label_characters)

    def _pipeline(self):
        """rapidocr's whole pipeline; only an engine on its bundled recogniser has it."""
        self._load()
        if self._ocr is None:
            raise RuntimeError(f"rapidocr's pipeline does not run with recogniser {self.model}")
        return self._ocr

    def detect(self, bgr: np.ndarray) -> list[np.ndarray]:
        """Text boxes (4x2 corner arrays) from rapidocr's detector, for whole-image search."""
        detector = self._pipeline()._load_det_model()
        with self._run_lock:
            result = detector(bgr)
        return [] if result.boxes is None else list(result.boxes)

    def read_whole_image(self, bgr: np.ndarray) -> list[tuple[np.ndarray, TextRead]]:
        """The baseline: rapidocr's full pipeline (detect, classify, recognise) on the image."""
        pipeline = self._pipeline()
        with self._run_lock:
            result = pipeline(bgr)
        if not getattr(result, "txts", None):
            return []
        return [
            (np.asarray(b), TextRead(t, float(s)))
            for b, t, s in zip(result.boxes, result.txts, result.scores, strict=True)
        ]


def _load_recogniser(
    path: Path,
) -> tuple[list[str], Callable[[np.ndarray], np.ndarray], dict[str, float]]:
    """(characters with the CTC blank first, batch -> probabilities, input form) of a
    recogniser file; the input form holds its `stretch` and `max_width`, where it says."""
    session = open_session(path)
    meta = session.get_modelmeta().custom_metadata_map
    if "character" not in meta:
        raise ValueError(f"{path}: no 'character' metadata (the recogniser's characters)")
    name = session.get_inputs()[0].name
    run = lambda batch: session.run(None, {name: batch})[0]  # noqa: E731
    return ["blank", *meta["character"].splitlines()], run, recogniser_form(meta, path)


def recogniser_form(meta: Mapping[str, str], source: Path | str) -> dict[str, float]:
    """How a recogniser file reads crops: its `stretch` and `max_width` metadata, where
    present, as numbers; a ValueError naming `source` and the key if one is malformed."""
    form: dict[str, float] = {}
    for key, high in (("stretch", 8.0), ("max_width", 1024.0)):
        if key not in meta:
            continue
        try:
            form[key] = float(meta[key])
        except ValueError:
            raise ValueError(f"{source}: metadata {key}={meta[key]!r} is not a number") from None
        if not 0 < form[key] <= high:
            raise ValueError(f"{source}: metadata {key}={meta[key]} is not in (0, {high:g}]")
    return form


_shared: dict[Path | None, OcrEngine] = {}
_shared_lock = threading.Lock()


def shared_engine(model: Path | None = None) -> OcrEngine:
    """The process-wide engine for a recogniser file (None: rapidocr's), created on first use."""
    with _shared_lock:
        if model not in _shared:
            _shared[model] = OcrEngine(model=model)
        return _shared[model]
