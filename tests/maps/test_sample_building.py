"""The shipped sample building keeps the paper's layout (Table 1) and is valid."""

from __future__ import annotations

import math
from collections import Counter

import pytest

from maps.index import BuildingIndex
from maps.io import default_building_path, load_building
from maps.model import Building
from maps.validation import validate


@pytest.fixture(scope="module")
def building() -> Building:
    return load_building(default_building_path())


def test_stations_as_in_table_1(building: Building) -> None:
    floors = {f.number: f for f in building.floors}
    assert Counter(s.kind for s in floors[2].stations) == {"lab": 6, "charger": 2}
    assert len(floors[3].stations) == 4
    assert {"ch_2a", "ch_2b", "st_sample_prep", "st_plate_reader"} <= {
        s.id for f in building.floors for s in f.stations
    }


def test_sample_is_valid_and_covered_within_one_metre(building: Building) -> None:
    assert validate(building) == []
    assert validate(building, coverage_radius_m=1.0) == []


def test_orientations_mixed_and_references_differ(building: Building) -> None:
    orientations = {lm.orientation for f in building.floors for lm in f.landmarks}
    assert orientations == {0.0, 90.0, 180.0, -90.0}
    refs = {(f.reference.x, f.reference.y) for f in building.floors}
    assert len(refs) == 2


def test_elevator_shaft_is_at_one_building_position(building: Building) -> None:
    index = BuildingIndex(building)
    (elevator,) = building.elevators
    assert set(elevator.entries) == set(elevator.cabins) == {2, 3}
    cabins = {(index.node(f, n).x, index.node(f, n).y) for f, n in elevator.cabins.items()}
    assert len(cabins) == 1
    for floor, node_id in elevator.entries.items():
        entry, cabin = index.node(floor, node_id), index.node(floor, elevator.cabins[floor])
        assert math.dist((entry.x, entry.y), (cabin.x, cabin.y)) == pytest.approx(1.5)


def test_stations_lie_beside_the_backbone(building: Building) -> None:
    for floor in building.floors:
        nodes = {n.id: n for n in floor.nodes}
        backbone = next(p for p in floor.paths if p.kind == "backbone")
        for station in floor.stations:
            node = nodes[station.node]
            off = min(math.dist((node.x, node.y), (nodes[k].x, nodes[k].y)) for k in backbone.nodes)
            assert 1.5 <= off <= 2.5


def test_one_door_on_floor_2(building: Building) -> None:
    floors = {f.number: f for f in building.floors}
    assert [d.path for d in floors[2].doors] == ["f2_backbone"]
