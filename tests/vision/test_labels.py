"""Floor label normalisation and aliases."""

from __future__ import annotations

from robot_agent.vision.labels import LabelMatcher, normalise_label


def test_normalise_case_spaces_and_punctuation() -> None:
    assert normalise_label(" b 1.") == "B1"
    assert normalise_label("p2") == "P2"


def test_ground_floor_aliases_match_each_other_but_exact_wins() -> None:
    matcher = LabelMatcher({"G": ["0", "E", "EG"]})
    assert matcher.match_quality("G", "g") == 1.0
    assert matcher.match_quality("G", "0") == 0.9
    assert matcher.match_quality("0", "EG") == 0.9
    assert matcher.match_quality("G", "1") == 0.0
    assert matcher.match_quality("1", "") == 0.0


def test_no_aliases_means_exact_only() -> None:
    assert LabelMatcher().match_quality("G", "0") == 0.0
