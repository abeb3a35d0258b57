"""Floor labels: normalise what OCR reads and what a job asks for, with per-building aliases."""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence

# Punctuation OCR adds around a label, and the marks panels print beside one: the star of
# the main entrance floor, arrows; never the minus of a floor under the ground.
_NOISE = re.compile(r"[\s._:·'\"`|()\[\]*★☆✱✶⭑<>←→↑↓▲▼△▽◀▶►◄]+")


def normalise_label(text: str) -> str:
    """Upper case without spaces, punctuation and marks ("b 1." -> "B1", "★EG" -> "EG")."""
    return _NOISE.sub("", text).upper()


class LabelMatcher:
    """Decides whether a read label names the wanted floor.

    `aliases` maps a canonical label to other spellings of the same floor, e.g.
    `{"G": ["0", "E", "EG"]}`: asking for any of them accepts any other. An exact read
    is preferred to an alias read (see `match_quality`).
    """

    def __init__(self, aliases: Mapping[str, Sequence[str]] | None = None) -> None:
        self._group: dict[str, frozenset[str]] = {}
        for canonical, others in (aliases or {}).items():
            group = frozenset({normalise_label(canonical), *(normalise_label(o) for o in others)})
            for member in group:
                self._group[member] = self._group.get(member, frozenset()) | group

    def spellings(self, wanted: str) -> frozenset[str]:
        """Every normalised spelling accepted for `wanted`."""
        key = normalise_label(wanted)
        return self._group.get(key, frozenset({key}))

    def match_quality(self, wanted: str, read: str) -> float:
        """1.0 for the same label, 0.9 for an alias of it, 0.0 otherwise."""
        want, got = normalise_label(wanted), normalise_label(read)
        if not got:
            return 0.0
        if got == want:
            return 1.0
        return 0.9 if got in self.spellings(want) else 0.0
