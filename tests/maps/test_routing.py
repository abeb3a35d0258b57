"""Backbone routing across floors (3.3.2)."""

from __future__ import annotations

import math

import pytest

from maps.generate import celisca_building, synthetic_building
from maps.index import BuildingIndex
from maps.model import Building, Elevator, Floor, Node, Path
from maps.routing import DriveLeg, NoRoute, RideLeg, Router, nearest_node


@pytest.fixture(scope="module")
def router() -> Router:
    return Router(celisca_building(), speed_m_s=0.5, elevator_wait_s=20.0, door_s=4.0)


def test_same_floor_route_follows_subpath_backbone_subpath(router: Router) -> None:
    route = router.station_route("ch_2a", "st_storage")
    (leg,) = route.legs
    assert isinstance(leg, DriveLeg)
    assert leg.nodes == ["ch_2a", "f2_k1", "f2_k2", "f2_k3", "f2_k4", "st_storage"]
    # 1.5 + 5 + 6 + 5 + 2.5 metres, in the building frame (floor 2 reference is (10, 5)).
    assert route.length_m == pytest.approx(20.0)
    assert leg.points[0] == (13.0, 3.5)
    # 40 s driving at 0.5 m/s plus one automatic door (f2_k2-f2_k3) at 4 s.
    assert route.cost_s == pytest.approx(44.0)


def test_route_across_floors_rides_the_elevator(router: Router) -> None:
    route = router.station_route("st_sample_prep", "st_plate_reader")
    kinds = [type(leg) for leg in route.legs]
    assert kinds == [DriveLeg, RideLeg, DriveLeg]
    first, ride, last = route.legs
    assert first.nodes[-2:] == ["f2_lift", "f2_cabin"]
    assert ride == RideLeg("E1", 2, 3)
    assert last.nodes[:2] == ["f3_cabin", "f3_lift"]
    assert last.nodes[-1] == "st_plate_reader"
    assert first.points[-1] == last.points[0]  # the same shaft
    assert route.length_m == pytest.approx(2 + 17 + 1.5 + 1.5 + 17 + 2)
    # drive 41 m / 0.5 + door 4 + ride (4 s per floor + 6 s doors + 20 s wait)
    assert route.cost_s == pytest.approx(82 + 4 + 30)
    assert route.floors == [2, 3]


def test_route_to_itself_is_one_point(router: Router) -> None:
    route = router.route((2, "f2_k1"), (2, "f2_k1"))
    assert route.length_m == 0 and route.cost_s == 0
    assert route.legs == [DriveLeg(2, ["f2_k1"], [(13.0, 5.0)])]


def test_unknown_node_and_station_are_named(router: Router) -> None:
    with pytest.raises(NoRoute, match="floor 2 has no node 'nowhere'"):
        router.route((2, "nowhere"), (3, "f3_k0"))
    with pytest.raises(NoRoute, match="no floor 7"):
        router.route((7, "f2_k0"), (3, "f3_k0"))
    with pytest.raises(NoRoute, match="unknown station 'st_x'"):
        router.station_route("st_x", "st_pcr")


def _two_floors(with_elevator: bool) -> Building:
    floors = []
    for number in (0, 1):
        floors.append(
            Floor(
                number=number,
                nodes=[
                    Node(id="a", x=0, y=0),
                    Node(id="b", x=4, y=0),
                    Node(id="lone", x=9, y=9),
                    Node(id="lift", x=8, y=0, kind="elevator_entry"),
                    Node(id="cab", x=9, y=0, kind="cabin"),
                ],
                paths=[
                    Path(id=f"bb{number}", kind="backbone", nodes=["a", "b", "lift"]),
                    Path(id=f"el{number}", kind="elevator", nodes=["lift", "cab"]),
                ],
            )
        )
    elevators = [
        Elevator(
            id="E", entries={0: "lift", 1: "lift"}, cabins={0: "cab", 1: "cab"}, cabin_landmark=99
        )
    ]
    return Building(name="t", floors=floors, elevators=elevators if with_elevator else [])


def test_unreachable_parts_are_named() -> None:
    router = Router(_two_floors(with_elevator=True))
    with pytest.raises(NoRoute, match="floor 1 / lone cannot be reached from any elevator"):
        router.route((0, "a"), (1, "lone"))
    with pytest.raises(NoRoute, match="floor 0 / lone cannot reach any elevator"):
        router.route((0, "lone"), (1, "a"))
    with pytest.raises(NoRoute, match="floor 0 / lone is not connected to floor 0 / a"):
        router.route((0, "a"), (0, "lone"))
    with pytest.raises(NoRoute, match="no elevator connects floor 0 to floor 1"):
        Router(_two_floors(with_elevator=False)).route((0, "a"), (1, "a"))


def test_ride_cost_grows_with_floors_and_the_nearer_elevator_wins() -> None:
    building = synthetic_building(floors=6, stations_per_floor=20, elevators=2, landmarks=False)
    router = Router(building, elevator_wait_s=10.0)
    # Station 0 is at the west end: the west elevator E1 is nearer.
    route = router.route((0, "st_0_0"), (5, "st_5_0"))
    rides = [leg for leg in route.legs if isinstance(leg, RideLeg)]
    assert rides == [RideLeg("E1", 0, 5)]
    east = router.route((0, "st_0_19"), (5, "st_5_19"))
    assert [leg for leg in east.legs if isinstance(leg, RideLeg)] == [RideLeg("E2", 0, 5)]
    one = router.route((0, "st_0_0"), (1, "st_1_0")).cost_s
    five = route.cost_s
    assert five - one == pytest.approx(4 * building.elevators[0].travel_time_per_floor)


def test_route_points_are_the_nodes_in_building_frame() -> None:
    building = synthetic_building(floors=3, stations_per_floor=10, landmarks=False)
    router = Router(building)
    index = BuildingIndex(building)
    route = router.route((0, "st_0_3"), (2, "st_2_8"))
    driven = 0.0
    for leg in route.legs:
        if isinstance(leg, DriveLeg):
            for node_id, point in zip(leg.nodes, leg.points, strict=True):
                placed = index.node(leg.floor, node_id)
                assert (placed.x, placed.y) == point
            driven += sum(math.dist(a, b) for a, b in zip(leg.points, leg.points[1:], strict=False))
    assert route.length_m == pytest.approx(driven)


def test_nearest_node_uses_the_building_frame() -> None:
    index = BuildingIndex(celisca_building())
    assert nearest_node(index, 2, 18.2, 7.0) == "st_sample_prep"  # floor-local (8, 2)
    assert nearest_node(index, 2, 18.2, 7.0, kinds={"key"}) == "f2_k2"
    with pytest.raises(NoRoute):
        nearest_node(index, 9, 0, 0)
