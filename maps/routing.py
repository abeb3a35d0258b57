"""Backbone routing across floors (paper 3.3.2).

A route from A to B is A's subpath -> backbone -> (elevator path, ride, elevator path on the
other floor) -> backbone -> B's subpath. The graph is small: per floor, the nodes of its
backbone, subpath and elevator paths joined along those paths; between floors, ride edges
between an elevator's cabin nodes. Costs are seconds: driving at `speed_m_s` (plus
`door_s` per automatic door passed), a ride costs `travel_time_per_floor * floors +
door_time + elevator_wait_s` (3.3.2 (b)).

Queries are fast because the work is done once per map: all-pairs shortest paths per floor
and between the "portals" (cabin nodes). A query then only compares the few
start-portal / portal-goal combinations and walks the predecessor tables.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path

from maps.index import BuildingIndex
from maps.model import Building

_NONE = -9999  # scipy's "no predecessor"


class NoRoute(LookupError):
    """No route exists; the message names the unreachable part."""

    def __init__(self, message: str) -> None:
        self.message = message
        super().__init__(message)


def polyline_length(points: list[tuple[float, float]]) -> float:
    """Metres along `points` in order."""
    return sum(math.dist(a, b) for a, b in itertools.pairwise(points))


@dataclass(frozen=True, slots=True)
class DriveLeg:
    """Drive along `nodes` of one floor; `points` are the nodes in the building frame."""

    floor: int
    nodes: list[str]
    points: list[tuple[float, float]]

    @property
    def length_m(self) -> float:
        return polyline_length(self.points)


@dataclass(frozen=True, slots=True)
class RideLeg:
    """Ride elevator `elevator_id` from one floor to another (boarding at the cabin node)."""

    elevator_id: str
    from_floor: int
    to_floor: int


@dataclass(frozen=True, slots=True)
class Route:
    legs: list[DriveLeg | RideLeg]
    length_m: float  # metres driven
    cost_s: float  # estimated seconds, rides and waits included

    @property
    def floors(self) -> list[int]:
        """The floors visited, in order."""
        seen: list[int] = []
        for leg in self.legs:
            for f in (leg.floor,) if isinstance(leg, DriveLeg) else (leg.from_floor, leg.to_floor):
                if not seen or seen[-1] != f:
                    seen.append(f)
        return seen


@dataclass(slots=True)
class _FloorGraph:
    number: int
    ids: list[str]
    index: dict[str, int]
    points: list[tuple[float, float]]  # building frame
    cost: np.ndarray  # all-pairs seconds
    pred: np.ndarray  # all-pairs predecessors
    portals: list[int] = field(default_factory=list)  # portal numbers on this floor

    def walk(self, a: int, b: int) -> list[int]:
        """Node indices from a to b (both included); assumes b is reachable from a."""
        out = [b]
        row = self.pred[a]
        while b != a:
            b = int(row[b])
            out.append(b)
        out.reverse()
        return out


@dataclass(frozen=True, slots=True)
class _Portal:
    elevator_id: str
    floor: int
    node: int  # index in its floor graph


class Router:
    """Shortest routes over the backbone graph of one building (3.3.2)."""

    def __init__(
        self,
        building: Building,
        speed_m_s: float = 0.5,
        elevator_wait_s: float = 20.0,
        door_s: float = 4.0,
    ) -> None:
        self.index = BuildingIndex(building)
        self.speed_m_s = speed_m_s
        self.elevator_wait_s = elevator_wait_s
        self.door_s = door_s
        self._floors: dict[int, _FloorGraph] = {
            f.number: self._floor_graph(f.number) for f in building.floors
        }
        self._portals: list[_Portal] = []
        for elevator in building.elevators:
            for floor_number, node_id in sorted(elevator.cabins.items()):
                graph = self._floors.get(floor_number)
                if graph is None or node_id not in graph.index:
                    continue
                graph.portals.append(len(self._portals))
                self._portals.append(_Portal(elevator.id, floor_number, graph.index[node_id]))
        self._portal_cost, self._portal_pred = self._portal_graph()

    def _floor_graph(self, number: int) -> _FloorGraph:
        floor = self.index.floors[number]
        placed = self.index.floor_nodes[number]
        ids = [p.node.id for p in placed]
        index = {node_id: k for k, node_id in enumerate(ids)}
        points = [(p.x, p.y) for p in placed]
        doors = {(d.path, frozenset((d.a, d.b))) for d in floor.doors}
        weights: dict[tuple[int, int], float] = {}
        for path in floor.paths:
            for a, b in zip(path.nodes, path.nodes[1:], strict=False):
                if a not in index or b not in index or a == b:
                    continue  # validation reports it
                i, j = sorted((index[a], index[b]))
                cost = math.dist(points[i], points[j]) / self.speed_m_s
                if (path.id, frozenset((a, b))) in doors:
                    cost += self.door_s
                cost = max(cost, 1e-9)  # coincident nodes stay connected
                weights[(i, j)] = min(weights.get((i, j), math.inf), cost)
        n = len(ids)
        rows = [i for i, _ in weights]
        cols = [j for _, j in weights]
        matrix = csr_matrix((list(weights.values()), (rows, cols)), shape=(n, n))
        cost, pred = shortest_path(matrix, directed=False, return_predecessors=True)
        return _FloorGraph(number, ids, index, points, cost, pred)

    def _ride_cost(self, elevator_id: str, from_floor: int, to_floor: int) -> float:
        return sum(self.ride_phases_s(RideLeg(elevator_id, from_floor, to_floor)))

    def ride_phases_s(self, leg: RideLeg) -> tuple[float, float]:
        """A ride's cost split into the elevator handler's two phases (3.4): the entry
        (`elevator_wait_s`: pose check, entry button, door, enter) and the ride itself
        (`travel_time_per_floor` per floor and the car's `door_time`)."""
        elevator = self.index.elevators[leg.elevator_id]
        floors = abs(leg.to_floor - leg.from_floor)
        return self.elevator_wait_s, elevator.travel_time_per_floor * floors + elevator.door_time

    def _portal_graph(self) -> tuple[np.ndarray, np.ndarray]:
        n = len(self._portals)
        dense = np.full((n, n), np.inf)
        for p, a in enumerate(self._portals):
            dense[p, p] = 0.0
            for q, b in enumerate(self._portals):
                if p == q:
                    continue
                if a.floor == b.floor:
                    dense[p, q] = self._floors[a.floor].cost[a.node, b.node]
                elif a.elevator_id == b.elevator_id:
                    dense[p, q] = self._ride_cost(a.elevator_id, a.floor, b.floor)
        if n == 0:
            return dense, np.zeros((0, 0), dtype=np.int32)
        finite = np.where(np.isfinite(dense), dense, 0.0)
        cost, pred = shortest_path(
            csr_matrix(finite), method="FW", directed=True, return_predecessors=True
        )
        # shortest_path drops explicit zeros as "no edge"; portals on one node cost 0 anyway.
        return cost, pred

    def _graph(self, floor: int, node_id: str) -> tuple[_FloorGraph, int]:
        graph = self._floors.get(floor)
        if graph is None:
            raise NoRoute(f"the building has no floor {floor}")
        k = graph.index.get(node_id)
        if k is None:
            raise NoRoute(f"floor {floor} has no node {node_id!r}")
        return graph, k

    def route(self, start: tuple[int, str], goal: tuple[int, str]) -> Route:
        """The cheapest route from (floor, node id) `start` to `goal`.

        Raises NoRoute naming the unknown node or the part that cannot be reached.
        """
        start_graph, s = self._graph(*start)
        goal_graph, g = self._graph(*goal)
        best = math.inf
        best_pair: tuple[int, int] | None = None
        if start_graph is goal_graph:
            best = float(start_graph.cost[s, g])
        for p in start_graph.portals:
            to_p = start_graph.cost[s, self._portals[p].node]
            if not math.isfinite(to_p):
                continue
            for q in goal_graph.portals:
                total = float(
                    to_p + self._portal_cost[p, q] + goal_graph.cost[self._portals[q].node, g]
                )
                if total < best:
                    best, best_pair = total, (p, q)
        if not math.isfinite(best):
            raise NoRoute(self._explain(start, goal, start_graph, s, goal_graph, g))
        if best_pair is None:
            legs: list[DriveLeg | RideLeg] = [self._drive(start_graph, s, g)]
        else:
            legs = self._legs(start_graph, s, goal_graph, g, *best_pair)
        length = sum(leg.length_m for leg in legs if isinstance(leg, DriveLeg))
        return Route(legs=legs, length_m=length, cost_s=best)

    def station_route(self, from_station_id: str, to_station_id: str) -> Route:
        """The cheapest route between two stations' nodes; NoRoute for an unknown station."""
        ends = []
        for station_id in (from_station_id, to_station_id):
            found = self.index.station(station_id)
            if found is None:
                raise NoRoute(f"unknown station {station_id!r}")
            floor, station = found
            ends.append((floor, station.node))
        return self.route(ends[0], ends[1])

    def _drive(self, graph: _FloorGraph, a: int, b: int) -> DriveLeg:
        walk = graph.walk(a, b)
        return DriveLeg(graph.number, [graph.ids[k] for k in walk], [graph.points[k] for k in walk])

    def _legs(
        self, start_graph: _FloorGraph, s: int, goal_graph: _FloorGraph, g: int, p: int, q: int
    ) -> list[DriveLeg | RideLeg]:
        chain = [q]
        row = self._portal_pred[p]
        while chain[-1] != p:
            chain.append(int(row[chain[-1]]))
        chain.reverse()
        legs: list[DriveLeg | RideLeg] = []
        first = self._portals[p]
        legs.append(self._drive(start_graph, s, first.node))
        for a, b in itertools.pairwise(chain):
            pa, pb = self._portals[a], self._portals[b]
            if pa.floor == pb.floor:
                legs.append(self._drive(self._floors[pa.floor], pa.node, pb.node))
            else:
                legs.append(RideLeg(pa.elevator_id, pa.floor, pb.floor))
        legs.append(self._drive(goal_graph, self._portals[q].node, g))
        return [leg for leg in legs if not isinstance(leg, DriveLeg) or len(leg.nodes) > 1]

    def _explain(
        self,
        start: tuple[int, str],
        goal: tuple[int, str],
        start_graph: _FloorGraph,
        s: int,
        goal_graph: _FloorGraph,
        g: int,
    ) -> str:
        where_s = f"floor {start[0]} / {start[1]}"
        where_g = f"floor {goal[0]} / {goal[1]}"
        if start_graph is goal_graph:
            return f"{where_g} is not connected to {where_s}"
        for number, graph in ((start[0], start_graph), (goal[0], goal_graph)):
            if not graph.portals:
                return (
                    f"no elevator connects floor {start[0]} to floor {goal[0]} "
                    f"(floor {number} has no elevator cabin)"
                )
        if not any(
            math.isfinite(start_graph.cost[s, self._portals[p].node]) for p in start_graph.portals
        ):
            return f"{where_s} cannot reach any elevator on floor {start[0]}"
        if not any(
            math.isfinite(goal_graph.cost[self._portals[q].node, g]) for q in goal_graph.portals
        ):
            return f"{where_g} cannot be reached from any elevator on floor {goal[0]}"
        return f"no elevator connects floor {start[0]} to floor {goal[0]}"


def nearest_node(
    index: BuildingIndex, floor: int, x: float, y: float, kinds: set[str] | None = None
) -> str:
    """Id of the node of `floor` nearest to building-frame (x, y), optionally only of `kinds`.

    Raises NoRoute when the floor has no such node.
    """
    best_id, best_d = None, math.inf
    for placed in index.floor_nodes.get(floor, ()):
        if kinds is not None and placed.node.kind not in kinds:
            continue
        d = (placed.x - x) ** 2 + (placed.y - y) ** 2
        if d < best_d:
            best_id, best_d = placed.node.id, d
    if best_id is None:
        raise NoRoute(f"floor {floor} has no {'/'.join(sorted(kinds)) if kinds else ''} nodes")
    return best_id
