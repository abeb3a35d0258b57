"""The wide-crop check of `PanelReader.face_answers`: a one-character floor read on a
button whose wider crop holds a longer label ("7" inside "17") is no answer.

The photo engine is replaced by one that reads every wide crop as a given text, so the
rule is tested apart from what the recogniser makes of an image.
"""

from __future__ import annotations

import numpy as np

from robot_agent.vision.ocr import TextRead
from robot_agent.vision.panel import PanelReader
from robot_agent.vision.settings import VisionSettings

CUT = 0.75


class _WideReads:
    """An OCR engine that reads each crop as `text` at `score`, and counts the crops."""

    def __init__(self, text: str, score: float) -> None:
        self.text, self.score, self.crops = text, score, 0

    def read(self, crops: list[np.ndarray]) -> list[TextRead]:
        self.crops += len(crops)
        return [TextRead(self.text, self.score) for _ in crops]


def _answers(label: str, own: str, wide: str, wide_score: float = 0.9):
    """(answer for `label`, crops read wide) on one button reading `own`, whose wide
    crop reads `wide`."""
    engine = _WideReads(wide, wide_score)

    class Reader(PanelReader):
        @property
        def photo_engine(self):  # type: ignore[override]
            return engine

    image = np.full((200, 200, 3), 128, np.uint8)
    buttons = [((80.0, 80.0, 40.0, 40.0), TextRead(own, 0.95))]
    reader = Reader(VisionSettings(floor_aliases={}))
    return reader.face_answers(image, [label], min_score=CUT, buttons=buttons)[label], engine.crops


def test_a_digit_inside_a_longer_wide_read_is_no_answer() -> None:
    assert _answers("7", "7", "17")[0] is None
    assert _answers("7", "7", "71")[0] is None


def test_the_wide_read_must_be_sure_and_hold_the_floor() -> None:
    kept, crops = _answers("7", "7", "17", wide_score=0.3)  # unsure wide read: kept
    assert kept is not None and kept[2].text == "7" and crops == 1
    assert _answers("7", "7", "18")[0] is not None  # another label: not a part of it
    assert _answers("7", "7", "7")[0] is not None  # the same label: nothing longer


def test_longer_floors_are_not_read_wide() -> None:
    kept, crops = _answers("12", "12", "112")
    assert kept is not None and kept[2].text == "12" and crops == 0
