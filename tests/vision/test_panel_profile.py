"""The panel profile: in the map (validated against the elevator's floors), in a file, as labels."""

from __future__ import annotations

from pathlib import Path

import pytest

from maps.io import load_building
from maps.model import PanelProfile
from maps.validation import validate
from robot_agent.vision.panel_profile import ProfileError, ReadingProfile, load_profile

SAMPLE = Path(__file__).resolve().parents[2] / "maps" / "buildings" / "celisca.yaml"


def test_the_sample_building_elevator_has_a_profile_and_validates() -> None:
    building = load_building(SAMPLE)
    elevator = building.elevators[0]
    assert elevator.panel is not None and elevator.panel.label_side == "left"
    assert elevator.panel_label(3) == "3"
    assert validate(building) == []


def test_a_profile_label_for_a_floor_the_elevator_does_not_serve_is_a_problem() -> None:
    building = load_building(SAMPLE)
    building.elevators[0].panel = PanelProfile(labels={2: "2", 3: "3", 7: "7"})
    problems = [str(p) for p in validate(building)]
    assert any("floor 7" in p and "does not serve" in p for p in problems), problems


def test_a_label_given_to_two_floors_is_a_problem() -> None:
    building = load_building(SAMPLE)
    building.elevators[0].panel = PanelProfile(labels={2: "EG", 3: "eg"})
    building.elevators[0].button_labels = {}
    assert any("given to 2 floors" in str(p) for p in validate(building))


def test_the_profile_label_wins_over_the_number() -> None:
    building = load_building(SAMPLE)
    elevator = building.elevators[0]
    elevator.button_labels = {}
    elevator.panel = PanelProfile(labels={2: "EG", 3: "1.OG"})
    assert elevator.panel_label(2) == "EG" and elevator.panel_label(3) == "1.OG"
    profile = ReadingProfile.from_map(elevator.panel)
    assert profile.label_for("2") == "EG"  # a floor number of the map
    assert profile.label_for("1og") == "1.OG"  # the label, compared normalised
    with pytest.raises(ProfileError, match="not on this panel"):
        profile.label_for("5")


def test_labels_from_the_command_line() -> None:
    profile = ReadingProfile.from_labels("-1, 0,1,2")
    assert profile.labels == ("-1", "0", "1", "2")
    with pytest.raises(ProfileError):
        ReadingProfile.from_labels(" , ")
    with pytest.raises(ProfileError, match="more than once"):
        ReadingProfile.from_labels("1,2,1")


def test_profile_files(tmp_path: Path) -> None:
    good = tmp_path / "p.yaml"
    good.write_text("labels: {-1: '-1', 0: EG, 1: '1'}\nlabel_side: right\n")
    profile = load_profile(good)
    assert profile.labels == ("-1", "EG", "1") and profile.label_side == "right"
    as_json = tmp_path / "p.json"
    as_json.write_text('{"panel": {"labels": {"0": "EG", "1": "1"}}}')
    assert load_profile(as_json).floors == {0: "EG", 1: "1"}
    for text, why in (
        ("labels: {}", "labels"),
        ("labels: {1: '1'}\nlabel_side: above\n", "label_side"),
        ("- 1\n- 2\n", "mapping"),
        ("labels: [1, 2", "not YAML"),
    ):
        bad = tmp_path / "bad.yaml"
        bad.write_text(text)
        with pytest.raises(ProfileError, match=why):
            load_profile(bad)
    with pytest.raises(ProfileError, match="cannot read"):
        load_profile(tmp_path / "missing.yaml")
