"""A job as one VDA 5050 order (backend/vda5050/orders.py) on the sample building."""

from __future__ import annotations

import pytest

from backend.vda5050 import schemas
from backend.vda5050.orders import Plan, Planner, StationAction, cabin_of
from maps.index import BuildingIndex
from maps.io import default_building_path, load_building
from maps.routing import NoRoute, Router

HEADER = {
    "headerId": 0,
    "timestamp": "2026-12-22T06:00:00.00Z",
    "version": "2.1.0",
    "manufacturer": "Acme",
    "serialNumber": "V1",
}


@pytest.fixture(scope="module")
def planner() -> Planner:
    building = load_building(default_building_path())
    return Planner(BuildingIndex(building), Router(building))


def job_plan(planner: Planner, source: str, destination: str) -> Plan:
    pick = StationAction("job-1-pick", "pick", source, "job-1")
    drop = StationAction("job-1-drop", "drop", destination, "job-1")
    return planner.plan(
        (2, "ch_2b"),
        [
            planner.station_stop(source, pick),
            planner.station_stop(destination, drop),
            planner.station_stop("ch_2b"),
        ],
    )


def gates(plan: Plan) -> list[tuple[str, str]]:
    return [(e.edge_id, e.gate.kind) for e in plan.edges if e.gate is not None]


def test_single_floor_job_is_one_order_with_the_door_and_actions_as_gates(planner: Planner) -> None:
    plan = job_plan(planner, "st_sample_prep", "st_centrifuge")
    ids = [n.node_id for n in plan.nodes]
    assert ids[0] == "ch_2b" and ids[-1] == "ch_2b"
    assert ids.count("st_sample_prep") == 1 and ids.count("st_centrifuge") == 1
    # Door D2 (controller) on f2_k2-f2_k3, both ways: its edges wait for the door.
    assert gates(plan) == [("f2_k2-f2_k3", "door"), ("f2_k3-f2_k2", "door")]
    source = ids.index("st_sample_prep")
    assert [a.action_type for a in plan.nodes[source].actions] == ["pick"]
    # The base ends at the first gate: the source (its pick must finish first).
    assert plan.next_gate(0) == source
    assert plan.next_gate(source + 1) == ids.index("f2_k2", source)  # then the door
    order = plan.order(HEADER, "job-1", 0, 0, plan.next_gate(0))
    assert schemas.problem("order", order) is None
    released = [n["released"] for n in order["nodes"]]
    assert released == [i <= source for i in range(len(ids))]
    assert [n["sequenceId"] for n in order["nodes"]] == list(range(0, 2 * len(ids), 2))
    assert [e["sequenceId"] for e in order["edges"]] == list(range(1, 2 * len(ids) - 1, 2))


def test_an_update_starts_at_the_last_base_node(planner: Planner) -> None:
    plan = job_plan(planner, "st_sample_prep", "st_centrifuge")
    source = plan.next_gate(0)
    update = plan.order(HEADER, "job-1", 1, source, plan.next_gate(source + 1))
    assert update["nodes"][0]["nodeId"] == "st_sample_prep"
    assert update["nodes"][0]["sequenceId"] == 2 * source
    assert update["edges"][0]["startNodeId"] == "st_sample_prep"
    assert schemas.problem("order", update) is None


def test_multifloor_job_enters_rides_and_leaves_the_car_in_map_frames(planner: Planner) -> None:
    plan = job_plan(planner, "st_sample_prep", "st_plate_reader")
    kinds = gates(plan)
    assert ("f2_lift-f2_cabin", "enter_car") in kinds
    assert ("E1:2-3", "ride") in kinds and ("E1:3-2", "ride") in kinds
    ride = next(e for e in plan.edges if e.edge_id == "E1:2-3")
    assert (ride.start, ride.end) == ("f2_cabin", "f3_cabin")
    enter = next(e for e in plan.edges if e.edge_id == "f2_lift-f2_cabin")
    assert enter.gate is not None and (enter.gate.from_floor, enter.gate.to_floor) == (2, 3)
    order = plan.order(HEADER, "job-1", 0, 0, len(plan.nodes) - 1)
    assert schemas.problem("order", order) is None
    reader = next(n for n in order["nodes"] if n["nodeId"] == "st_plate_reader")
    index = planner.index
    node = index.node(3, "st_plate_reader")
    assert node is not None
    assert reader["nodePosition"] == {
        "x": node.node.x,  # floor 3's own frame, not the building frame (reference 12, 5)
        "y": node.node.y,
        "mapId": "3",
        "allowedDeviationXY": 0.05,
    }


def test_unknown_station_and_unreachable_node_are_named(planner: Planner) -> None:
    with pytest.raises(LookupError, match="st_nowhere"):
        planner.station_stop("st_nowhere")
    with pytest.raises((NoRoute, LookupError), match=r"no node 'nowhere'"):
        planner.plan((2, "nowhere"), [planner.station_stop("st_sample_prep")])


def test_schema_problems_name_the_json_path() -> None:
    state = {**HEADER, "orderId": "", "orderUpdateId": 0}
    problem = schemas.problem("state", state)
    assert problem is not None and problem.path == "$" and "required" in problem.message
    order = job_order_with_bad_node()
    problem = schemas.problem("order", order)
    assert problem is not None and problem.path.startswith("$.nodes[0]")
    with pytest.raises(ValueError, match=r"\$\.nodes\[0\]"):
        schemas.check("order", order)


def job_order_with_bad_node() -> dict:
    return {
        **HEADER,
        "orderId": "job-1",
        "orderUpdateId": 0,
        "nodes": [{"nodeId": "a", "sequenceId": -1, "released": True, "actions": []}],
        "edges": [],
    }


def test_a_vehicle_on_either_cabin_node_is_in_the_car(planner: Planner) -> None:
    building = planner.index.building
    # After the ride the vehicle's map is floor 3 while its last node is still floor 2's
    # cabin node: it is in the car until it has left the cabin (the lease is held).
    assert cabin_of(building, "f2_cabin") == "E1"
    assert cabin_of(building, "f3_cabin") == "E1"
    assert cabin_of(building, "f3_lift") is None
