"""A LabFleet job as one VDA 5050 order: nodes and edges from the backbone route (3.3.2).

The route of each leg (charger -> source -> destination -> charger, paper 3.3.2 a-f) comes
from `maps.routing.Router`; its nodes are the order's nodes, with `nodePosition` in the
floor's map frame (the node's floor-local x, y; `mapId` is the floor number) and a `pick` at
the source and a `drop` at the destination station. Some edges have a *gate*: the master
control releases them into the base only once it holds — a door with a controller is open,
the elevator lease is held and the car stands open at the floor, the car has carried the
vehicle to the other floor. Nor is an edge leaving a node whose station action has not
finished. Everything past the first closed gate is horizon; each release is an order update
with the next `orderUpdateId`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

from maps.index import BuildingIndex
from maps.model import Building, Door
from maps.routing import DriveLeg, RideLeg, Router

GateKind = Literal["door", "enter_car", "ride"]
ActionType = Literal["pick", "drop"]


@dataclass(frozen=True, slots=True)
class StationAction:
    """A pick or drop at a station node (VDA 5050 predefined actions, blocking HARD)."""

    action_id: str
    action_type: ActionType
    station: str
    load_id: str

    def message(self) -> dict[str, Any]:
        return {
            "actionType": self.action_type,
            "actionId": self.action_id,
            "blockingType": "HARD",
            "actionParameters": [
                {"key": "stationName", "value": self.station},
                {"key": "loadId", "value": self.load_id},
            ],
        }


@dataclass(frozen=True, slots=True)
class Gate:
    """What must hold before an edge is released (see the module's docstring)."""

    kind: GateKind
    door: Door | None = None  # "door": a door with a controller on this stretch
    elevator: str | None = None  # "enter_car", "ride"
    from_floor: int | None = None
    to_floor: int | None = None


@dataclass(frozen=True, slots=True)
class PlanNode:
    node_id: str
    floor: int
    x: float  # floor map frame (floor-local), metres
    y: float
    actions: tuple[StationAction, ...] = ()


@dataclass(frozen=True, slots=True)
class PlanEdge:
    edge_id: str
    start: str
    end: str
    gate: Gate | None = None


@dataclass
class Plan:
    """The nodes of an order and the edges between them: `edges[i]` joins `nodes[i]` and
    `nodes[i + 1]`. Sequence ids: node i is 2i, edge i is 2i + 1 (VDA 5050 6.6)."""

    nodes: list[PlanNode]
    edges: list[PlanEdge] = field(default_factory=list)

    @staticmethod
    def node_seq(i: int) -> int:
        return 2 * i

    def next_gate(self, released: int) -> int:
        """The last node index the base may reach from `released` on: the start of the first
        edge at or after it that has a gate or leaves a node with actions (or the last node)."""
        for i in range(released, len(self.edges)):
            if self.edges[i].gate is not None or self.nodes[i].actions:
                return i
        return len(self.nodes) - 1

    def index_of_action(self, action_id: str) -> int | None:
        for i, node in enumerate(self.nodes):
            if any(a.action_id == action_id for a in node.actions):
                return i
        return None

    def order(
        self, header: dict[str, Any], order_id: str, update_id: int, stitch: int, base_end: int
    ) -> dict[str, Any]:
        """The order (update) message: nodes from `stitch` (the last base node already sent,
        0 for a new order) to the end, released up to node `base_end`."""
        nodes = [
            {
                "nodeId": node.node_id,
                "sequenceId": self.node_seq(i),
                "released": i <= base_end,
                "nodePosition": {
                    "x": round(node.x, 4),
                    "y": round(node.y, 4),
                    "mapId": str(node.floor),
                    "allowedDeviationXY": 0.05,
                },
                "actions": [a.message() for a in node.actions],
            }
            for i, node in enumerate(self.nodes)
            if i >= stitch
        ]
        edges = [
            {
                "edgeId": edge.edge_id,
                "sequenceId": self.node_seq(i) + 1,
                "released": i < base_end,
                "startNodeId": edge.start,
                "endNodeId": edge.end,
                "actions": [],
            }
            for i, edge in enumerate(self.edges)
            if i >= stitch
        ]
        return {
            **header,
            "orderId": order_id,
            "orderUpdateId": update_id,
            "nodes": nodes,
            "edges": edges,
        }


@dataclass(frozen=True, slots=True)
class Stop:
    """Where a leg of the job ends (floor, node) and what the vehicle does there."""

    floor: int
    node: str
    action: StationAction | None = None


class Planner:
    """Builds plans on one map version: routes from its backbone router, doors and cabins
    from its index."""

    def __init__(self, index: BuildingIndex, router: Router) -> None:
        self.index = index
        self.router = router
        self._doors: dict[tuple[int, frozenset[str]], Door] = {
            (floor.number, frozenset((door.a, door.b))): door
            for floor in index.building.floors
            for door in floor.doors
            if door.controller is not None  # doors without one open by a motion sensor
        }
        self._cabins: dict[tuple[int, str], str] = {
            (floor, node): elevator.id
            for elevator in index.building.elevators
            for floor, node in elevator.cabins.items()
        }

    def station_stop(self, station_id: str, action: StationAction | None = None) -> Stop:
        found = self.index.station(station_id)
        if found is None:
            raise LookupError(f"station {station_id!r} is not in the map")
        return Stop(found[0], found[1].node, action)

    def plan(self, start: tuple[int, str], stops: list[Stop]) -> Plan:
        """The plan from `start` through every stop in turn (NoRoute if one is unreachable)."""
        first = self._node(start[0], start[1])
        plan = Plan([first])
        here = start
        for stop in stops:
            route = self.router.route(here, (stop.floor, stop.node))
            for leg in route.legs:
                if isinstance(leg, RideLeg):
                    self._ride(plan, leg)
                else:
                    self._drive(plan, leg)
            if stop.action is not None:
                last = plan.nodes[-1]
                plan.nodes[-1] = PlanNode(
                    last.node_id, last.floor, last.x, last.y, (*last.actions, stop.action)
                )
            here = (stop.floor, stop.node)
        return plan

    def _node(self, floor: int, node_id: str) -> PlanNode:
        placed = self.index.node(floor, node_id)
        if placed is None:
            raise LookupError(f"floor {floor} has no node {node_id!r}")
        return PlanNode(node_id, floor, placed.node.x, placed.node.y)

    def _drive(self, plan: Plan, leg: DriveLeg) -> None:
        for a, b in zip(leg.nodes, leg.nodes[1:], strict=False):
            door = self._doors.get((leg.floor, frozenset((a, b))))
            gate: Gate | None = None
            if door is not None:
                gate = Gate("door", door=door)
            elif (leg.floor, b) in self._cabins and (leg.floor, a) not in self._cabins:
                elevator = self._cabins[(leg.floor, b)]
                gate = Gate("enter_car", elevator=elevator, from_floor=leg.floor)
            self._append(plan, self._node(leg.floor, b), gate, f"{a}-{b}")

    def _ride(self, plan: Plan, leg: RideLeg) -> None:
        elevator = self.index.elevators[leg.elevator_id]
        cabin = elevator.cabins[leg.to_floor]
        gate = Gate(
            "ride", elevator=leg.elevator_id, from_floor=leg.from_floor, to_floor=leg.to_floor
        )
        self._append(
            plan,
            self._node(leg.to_floor, cabin),
            gate,
            f"{leg.elevator_id}:{leg.from_floor}-{leg.to_floor}",
        )
        # The entry gate knows where the car goes.
        for i in range(len(plan.edges) - 2, -1, -1):
            edge = plan.edges[i]
            if edge.gate is not None and edge.gate.kind == "enter_car":
                plan.edges[i] = PlanEdge(
                    edge.edge_id,
                    edge.start,
                    edge.end,
                    Gate(
                        "enter_car",
                        elevator=leg.elevator_id,
                        from_floor=leg.from_floor,
                        to_floor=leg.to_floor,
                    ),
                )
                break

    @staticmethod
    def _append(plan: Plan, node: PlanNode, gate: Gate | None, edge_id: str) -> None:
        last = plan.nodes[-1]
        if node.node_id == last.node_id and node.floor == last.floor:
            return  # a leg starts where the last one ended
        plan.edges.append(PlanEdge(edge_id, last.node_id, node.node_id, gate))
        plan.nodes.append(node)


def distance_to(plan: Plan, i: int, floor: int, x: float, y: float) -> float:
    """Metres from (x, y) on `floor` (map frame) to node i (infinite on another floor)."""
    node = plan.nodes[i]
    return math.dist((node.x, node.y), (x, y)) if node.floor == floor else math.inf


def cabin_of(building: Building, node_id: str) -> str | None:
    """The elevator whose cabin node (on any floor) `node_id` is: a vehicle whose last node
    it is stands in that car, also after the car carried it to another floor's map."""
    for elevator in building.elevators:
        if node_id in elevator.cabins.values():
            return elevator.id
    return None


def floor_of(map_id: Any) -> int:
    """The floor number a VDA 5050 mapId names (mapId = the floor, as text); a number no
    floor has for anything else."""
    try:
        return int(str(map_id))
    except ValueError:
        return -(10**9)
