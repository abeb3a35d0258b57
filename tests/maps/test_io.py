"""YAML load/save of building maps."""

from __future__ import annotations

import pathlib

import pytest

from maps.generate import celisca_building
from maps.io import (
    MapFileError,
    building_from_dict,
    default_building_path,
    dump_building_yaml,
    load_building,
    save_building,
)


def test_default_building_is_shipped_and_loads() -> None:
    path = default_building_path()
    assert path.name == "celisca.yaml" and path.is_file()
    assert load_building(path) == celisca_building()


def test_save_then_load_gives_the_same_building(tmp_path: pathlib.Path) -> None:
    building = celisca_building()
    out = tmp_path / "b.yaml"
    save_building(building, out)
    assert load_building(out) == building
    assert building_from_dict(building.model_dump(mode="json")) == building


def test_yaml_keeps_elevator_floor_keys_as_numbers() -> None:
    text = dump_building_yaml(celisca_building())
    assert "    2: f2_lift" in text


def test_error_names_file_line_and_field(tmp_path: pathlib.Path) -> None:
    text = dump_building_yaml(celisca_building())
    bad = text.replace("{id: 2103, x: 3.0,", "{id: 2103, x: three,", 1)
    lines = bad.splitlines()
    line_no = next(k for k, line in enumerate(lines, start=1) if "x: three" in line)
    path = tmp_path / "bad.yaml"
    path.write_text(bad)
    with pytest.raises(MapFileError) as caught:
        load_building(path)
    (problem,) = caught.value.problems
    assert problem.startswith(f"{path}:{line_no}: floors[0].landmarks[2].x:")


def test_missing_field_names_its_parent_line(tmp_path: pathlib.Path) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text("name: x\nfloors:\n- number: 2\n  landmarks:\n  - {id: 1, x: 0.0}\n")
    with pytest.raises(MapFileError) as caught:
        load_building(path)
    assert caught.value.problems == [f"{path}:5: floors[0].landmarks[0].y: Field required"]


def test_yaml_syntax_error_names_the_line(tmp_path: pathlib.Path) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text("name: x\nfloors: [\n  - a: b\n   c: : d\n")
    with pytest.raises(MapFileError) as caught:
        load_building(path)
    assert str(path) in caught.value.problems[0]
    assert "not valid YAML" in caught.value.problems[0]


def test_unreadable_file_is_a_map_file_error(tmp_path: pathlib.Path) -> None:
    with pytest.raises(MapFileError, match="cannot read"):
        load_building(tmp_path / "missing.yaml")
