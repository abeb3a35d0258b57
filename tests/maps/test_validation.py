"""Map validation names each problem and its element (issue 3 item 2)."""

from __future__ import annotations

import pytest

from maps.generate import celisca_building
from maps.model import Building, Door, Landmark, Measurement, Node, Path, Station
from maps.validation import Problem, validate


@pytest.fixture
def building() -> Building:
    return celisca_building()


def floor(building: Building, number: int):
    return next(f for f in building.floors if f.number == number)


def messages(building: Building) -> list[str]:
    return [str(p) for p in validate(building)]


def test_sample_is_clean(building: Building) -> None:
    assert validate(building) == []


def test_landmark_id_used_on_two_floors(building: Building) -> None:
    floor(building, 3).landmarks[0].id = 2105
    assert Problem("floor 3 / landmark 2105", "landmark ID 2105 is also used on floor 2") in (
        validate(building)
    )


def test_cabin_landmark_id_clashing_with_a_floor_landmark(building: Building) -> None:
    building.elevators[0].cabin_landmark = 3104
    assert "elevator E1: cabin landmark ID 3104 is also used on floor 3" in messages(building)


def test_duplicate_node_station_and_path_ids(building: Building) -> None:
    f2 = floor(building, 2)
    f2.nodes.append(Node(id="f2_k1", x=50, y=50))
    floor(building, 3).stations.append(Station(id="ch_2a", name="dup", node="f3_k0"))
    floor(building, 3).paths.append(
        Path(id="f2_backbone", kind="subpath", nodes=["f3_k0", "f3_k1"])
    )
    found = messages(building)
    assert "floor 2 / node f2_k1: node id used twice" in found
    assert "station ch_2a: station id used twice (on floor 2 and floor 3)" in found
    assert "path f2_backbone: path id used twice (on floor 2 and floor 3)" in found


def test_unknown_references(building: Building) -> None:
    f2 = floor(building, 2)
    f2.paths.append(Path(id="p", kind="subpath", nodes=["f2_k0", "ghost"]))
    f2.stations.append(Station(id="st_ghost", name="Ghost", node="nowhere"))
    f2.doors.append(Door(id="D9", path="f2_backbone", a="f2_k0", b="f2_k3"))
    f2.doors.append(Door(id="D8", path="nopath", a="f2_k0", b="f2_k1"))
    f2.measurements.append(Measurement(from_id=2101, to_id=4444, dx=1, dy=0))
    f2.origin_landmark = 9999
    found = messages(building)
    assert "floor 2 / path p: unknown node 'ghost'" in found
    assert "floor 2 / station st_ghost: unknown node 'nowhere'" in found
    assert "floor 2 / door D9: 'f2_k0' and 'f2_k3' are not neighbours on path 'f2_backbone'" in (
        found
    )
    assert "floor 2 / door D8: unknown path 'nopath'" in found
    assert f"floor 2 / measurement {len(f2.measurements)}: unknown landmark 4444" in found
    assert "floor 2: origin landmark 9999 is not a landmark of this floor" in found


def test_station_and_charger_not_reachable_from_backbone(building: Building) -> None:
    f2 = floor(building, 2)
    f2.paths = [p for p in f2.paths if p.id not in ("f2_sub_chargers",)]
    found = messages(building)
    assert "floor 2 / station ch_2a: charger node 'ch_2a' is not reachable from the backbone" in (
        found
    )
    assert "floor 2 / station ch_2b: charger node 'ch_2b' is not reachable from the backbone" in (
        found
    )


def test_elevator_without_entry_or_cabin_on_a_served_floor(building: Building) -> None:
    elevator = building.elevators[0]
    del elevator.entries[3]
    elevator.cabins[2] = "f2_k4"
    found = messages(building)
    assert "elevator E1: no entry node on floor 3" in found
    assert "elevator E1: cabin node 'f2_k4' on floor 2 is not of kind cabin" in found


def test_elevator_serving_a_missing_floor(building: Building) -> None:
    building.elevators[0].button_labels[4] = "4"
    assert "elevator E1: serves floor 4, which the building lacks" in messages(building)


def test_entry_and_cabin_not_joined(building: Building) -> None:
    f3 = floor(building, 3)
    f3.paths = [p for p in f3.paths if p.kind != "elevator"]
    assert (
        "elevator E1: no elevator path joins entry 'f3_lift' and cabin 'f3_cabin' on floor 3"
        in messages(building)
    )


def test_uncovered_stretch_is_located(building: Building) -> None:
    f2 = floor(building, 2)
    # Remove the landmarks at x = 10 and x = 12 on the backbone: 8 .. 14 has a gap.
    f2.landmarks = [lm for lm in f2.landmarks if (lm.x, lm.y) not in ((10.0, 0.0), (12.0, 0.0))]
    (problem,) = [p for p in validate(building) if "not within" in p.message]
    assert problem.element == "floor 2 / path f2_backbone"
    assert problem.message == (
        "stretch f2_k2-f2_k3 from (9.25, 0.00) to (12.75, 0.00) (3.50 m) is not within "
        "1.25 m of any landmark"
    )


def test_coverage_radius_is_a_setting(building: Building) -> None:
    assert validate(building, coverage_radius_m=0.5) != []
    assert validate(building, coverage_radius_m=1.0) == []


def test_cabin_landmark_too_close_to_the_sensor(building: Building) -> None:
    building.elevators[0].cabin_landmark_clearance = 1.0
    assert (
        "elevator E1: cabin landmark 1001 is 1 m above the sensor; StarGazer needs at least 1.1 m"
        in messages(building)
    )


def test_path_with_repeated_node(building: Building) -> None:
    f3 = floor(building, 3)
    f3.paths.append(Path(id="loop", kind="subpath", nodes=["f3_k0", "f3_k0"]))
    assert "floor 3 / path loop: node 'f3_k0' follows itself" in messages(building)


def test_landmark_added_far_away_does_not_matter(building: Building) -> None:
    floor(building, 2).landmarks.append(Landmark(id=2999, x=100, y=100))
    assert validate(building) == []
