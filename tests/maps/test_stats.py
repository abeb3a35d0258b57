"""Path counts of the backbone method versus static paths (paper Table 1)."""

from __future__ import annotations

from maps.generate import celisca_building
from maps.stats import building_path_counts, floor_path_counts, format_path_counts, path_counts


def test_sample_building_reproduces_table_1() -> None:
    building = celisca_building()
    floor2 = floor_path_counts(next(f for f in building.floors if f.number == 2))
    assert (floor2.stations, floor2.static_paths, floor2.backbone_paths) == (8, 56, 5)
    total = building_path_counts(building)
    assert (total.stations, total.static_paths, total.backbone_paths) == (12, 132, 9)
    assert (total.backbones, total.subpaths, total.elevator_paths) == (2, 6, 1)


def test_table_lists_every_floor_and_the_building() -> None:
    text = format_path_counts(path_counts(celisca_building()))
    lines = text.splitlines()
    assert len(lines) == 4
    assert lines[1].split()[:5] == ["floor", "2", "8", "56", "5"]
    assert lines[3].split()[:4] == ["building", "12", "132", "9"]
