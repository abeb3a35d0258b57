"""Map validation: every problem a map editor must fix, each naming its element.

Checks (issue 3 item 2): ids used twice (landmark IDs across all floors and cabins, node ids
per floor, path, station, door and elevator ids), references to unknown nodes, landmarks,
paths or floors, stations and chargers not reachable from their floor's backbone, elevators
without an entry or cabin node on a floor they serve, path stretches not within the
StarGazer's view of any landmark (about 1.25 m at 2.4 m ceiling height), and cabin landmarks
closer than 1.1 m to the sensor (paper 3.1: it cannot read them), and survey measurements
that do not fit the others (`maps.survey`, issue 19).

Two of these leave a map a robot can still drive, and a map editor may save it anyway
(`force`, recorded with the version): a measurement that does not fit (the landmark
positions stand as entered) and a stretch out of landmark view (the robot infers or
dead-reckons there, 3.2). Those problems have `override` set; every other one makes the map
unusable and is never saved.
"""

from __future__ import annotations

import itertools
import math
from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np
import yaml
from pydantic import ValidationError

from maps.io import parse_yaml
from maps.limits import MB, FileRefused, Limits
from maps.model import Building, Elevator, Floor
from maps.survey import floor_survey_problems

MIN_CABIN_CLEARANCE_M = 1.1  # paper 3.1
DEFAULT_COVERAGE_RADIUS_M = 1.25


@dataclass(frozen=True, slots=True)
class Problem:
    element: str  # e.g. "floor 2 / landmark 2412", "elevator E1"
    message: str
    override: bool = False  # a map editor may save the map anyway (see the module doc)

    def __str__(self) -> str:
        return f"{self.element}: {self.message}"


def validate(
    building: Building, coverage_radius_m: float = DEFAULT_COVERAGE_RADIUS_M
) -> list[Problem]:
    """All problems of the map, in a stable order; an empty list means the map is usable."""
    problems: list[Problem] = []
    problems += _unique_ids(building)
    for floor in building.floors:
        problems += _floor_references(floor)
        problems += _reachability(floor)
    problems += _elevators(building)
    problems += _coverage(building, coverage_radius_m)
    if not blocking(problems):  # a survey of unknown landmarks says nothing new
        problems += _survey(building)
    return problems


def blocking(problems: list[Problem]) -> list[Problem]:
    """The problems no `force` saves past."""
    return [p for p in problems if not p.override]


def _survey(building: Building) -> list[Problem]:
    """Measurements that do not fit the others, named by their row (`maps.survey`)."""
    return [
        Problem(f"floor {floor.number} / measurement {k + 1}", message, override=True)
        for floor in building.floors
        for k, message in floor_survey_problems(floor)
    ]


def _twice(values: list) -> list:
    return [v for v, n in Counter(values).items() if n > 1]


def _unique_ids(building: Building) -> list[Problem]:
    out: list[Problem] = []
    for number in _twice([f.number for f in building.floors]):
        out.append(Problem(f"floor {number}", "floor number used twice"))
    seen: dict[int, str] = {}
    for floor in building.floors:
        for lm in floor.landmarks:
            where = f"floor {floor.number}"
            if lm.id in seen:
                out.append(
                    Problem(
                        f"{where} / landmark {lm.id}",
                        f"landmark ID {lm.id} is also used on {seen[lm.id]}",
                    )
                )
            else:
                seen[lm.id] = where
    for elevator in building.elevators:
        if elevator.cabin_landmark in seen:
            out.append(
                Problem(
                    f"elevator {elevator.id}",
                    f"cabin landmark ID {elevator.cabin_landmark} is also used on "
                    f"{seen[elevator.cabin_landmark]}",
                )
            )
        else:
            seen[elevator.cabin_landmark] = f"elevator {elevator.id}"
    for floor in building.floors:
        for node_id in _twice([n.id for n in floor.nodes]):
            out.append(Problem(f"floor {floor.number} / node {node_id}", "node id used twice"))
    kinds = {
        "path": [(f.number, p.id) for f in building.floors for p in f.paths],
        "station": [(f.number, s.id) for f in building.floors for s in f.stations],
        "door": [(f.number, d.id) for f in building.floors for d in f.doors],
    }
    for kind, pairs in kinds.items():
        for element_id in _twice([i for _, i in pairs]):
            floors = sorted({n for n, i in pairs if i == element_id})
            where = " and ".join(f"floor {n}" for n in floors)
            out.append(Problem(f"{kind} {element_id}", f"{kind} id used twice (on {where})"))
    for elevator_id in _twice([e.id for e in building.elevators]):
        out.append(Problem(f"elevator {elevator_id}", "elevator id used twice"))
    return out


def _floor_references(floor: Floor) -> list[Problem]:
    out: list[Problem] = []
    here = f"floor {floor.number}"
    nodes = {n.id for n in floor.nodes}
    landmarks = {lm.id for lm in floor.landmarks}
    if floor.origin_landmark is not None and floor.origin_landmark not in landmarks:
        out.append(
            Problem(
                here, f"origin landmark {floor.origin_landmark} is not a landmark of this floor"
            )
        )
    for k, m in enumerate(floor.measurements):
        for end in (m.from_id, m.to_id):
            if end not in landmarks:
                out.append(Problem(f"{here} / measurement {k + 1}", f"unknown landmark {end}"))
    for path in floor.paths:
        element = f"{here} / path {path.id}"
        if len(path.nodes) < 2:
            out.append(Problem(element, "a path needs at least 2 nodes"))
        for node_id in path.nodes:
            if node_id not in nodes:
                out.append(Problem(element, f"unknown node {node_id!r}"))
        for a, b in zip(path.nodes, path.nodes[1:], strict=False):
            if a == b:
                out.append(Problem(element, f"node {a!r} follows itself"))
    for station in floor.stations:
        if station.node not in nodes:
            out.append(Problem(f"{here} / station {station.id}", f"unknown node {station.node!r}"))
    paths = {p.id: p for p in floor.paths}
    for door in floor.doors:
        element = f"{here} / door {door.id}"
        path = paths.get(door.path)
        if path is None:
            out.append(Problem(element, f"unknown path {door.path!r}"))
            continue
        pairs = {frozenset(pair) for pair in zip(path.nodes, path.nodes[1:], strict=False)}
        if frozenset((door.a, door.b)) not in pairs:
            out.append(
                Problem(
                    element, f"{door.a!r} and {door.b!r} are not neighbours on path {door.path!r}"
                )
            )
    return out


def _components(floor: Floor) -> dict[str, int]:
    """Node id -> connected-component label over the floor's paths."""
    parent: dict[str, str] = {n.id: n.id for n in floor.nodes}

    def find(x: str) -> str:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for path in floor.paths:
        known = [n for n in path.nodes if n in parent]
        for a, b in itertools.pairwise(known):
            parent[find(a)] = find(b)
    roots: dict[str, int] = {}
    return {n: roots.setdefault(find(n), len(roots)) for n in parent}


def _reachability(floor: Floor) -> list[Problem]:
    """3.3.2: every station and elevator entry must be reachable from the floor's backbone."""
    here = f"floor {floor.number}"
    backbones = [p for p in floor.paths if p.kind == "backbone"]
    if not backbones:
        if floor.stations:
            return [Problem(here, "floor has stations but no backbone path")]
        return []
    label = _components(floor)
    backbone_labels = {label[n] for p in backbones for n in p.nodes if n in label}
    out: list[Problem] = []
    for station in floor.stations:
        if station.node in label and label[station.node] not in backbone_labels:
            what = "charger" if station.kind == "charger" else "station"
            out.append(
                Problem(
                    f"{here} / station {station.id}",
                    f"{what} node {station.node!r} is not reachable from the backbone",
                )
            )
    return out


def _served_floors(elevator: Elevator) -> set[int]:
    return set(elevator.entries) | set(elevator.cabins) | set(elevator.button_labels)


def _panel_profile(elevator: Elevator, served: set[int]) -> list[Problem]:
    """The panel profile names only served floors, each label once, as `button_labels` do."""
    if elevator.panel is None:
        return []
    element = f"elevator {elevator.id}"
    out: list[Problem] = []
    labels = elevator.panel.labels
    for number, label in sorted(labels.items()):
        if number not in served:
            out.append(
                Problem(
                    element,
                    f"panel label {label!r} is for floor {number}, which the elevator does not "
                    f"serve (it serves {', '.join(str(f) for f in sorted(served))})",
                )
            )
        other = elevator.button_labels.get(number)
        if other is not None and other != label:
            out.append(
                Problem(
                    element,
                    f"floor {number}: panel label {label!r} and button label {other!r} differ",
                )
            )
    seen = Counter(normalise_panel_label(label) for label in labels.values())
    for label, count in sorted(seen.items()):
        if count > 1:
            out.append(Problem(element, f"panel label {label!r} is given to {count} floors"))
    return out


def normalise_panel_label(label: str) -> str:
    """A panel label as the robot compares them: upper case, no spaces or dots."""
    return "".join(ch for ch in label.upper() if not ch.isspace() and ch not in "._:")


def _elevators(building: Building) -> list[Problem]:
    out: list[Problem] = []
    floors = {f.number: f for f in building.floors}
    for elevator in building.elevators:
        element = f"elevator {elevator.id}"
        if elevator.cabin_landmark_clearance < MIN_CABIN_CLEARANCE_M:
            out.append(
                Problem(
                    element,
                    f"cabin landmark {elevator.cabin_landmark} is "
                    f"{elevator.cabin_landmark_clearance:g} m above the sensor; StarGazer needs "
                    f"at least {MIN_CABIN_CLEARANCE_M:g} m",
                )
            )
        served = _served_floors(elevator)
        out.extend(_panel_profile(elevator, served))
        if len(served) < 2:
            out.append(Problem(element, "an elevator must serve at least 2 floors"))
        for number in sorted(served):
            floor = floors.get(number)
            if floor is None:
                out.append(Problem(element, f"serves floor {number}, which the building lacks"))
                continue
            nodes = {n.id: n for n in floor.nodes}
            entry, cabin = elevator.entries.get(number), elevator.cabins.get(number)
            if entry is None:
                out.append(Problem(element, f"no entry node on floor {number}"))
            elif entry not in nodes:
                out.append(Problem(element, f"entry on floor {number}: unknown node {entry!r}"))
            if cabin is None:
                out.append(Problem(element, f"no cabin node on floor {number}"))
            elif cabin not in nodes:
                out.append(Problem(element, f"cabin on floor {number}: unknown node {cabin!r}"))
            elif nodes[cabin].kind != "cabin":
                out.append(
                    Problem(element, f"cabin node {cabin!r} on floor {number} is not of kind cabin")
                )
            if entry in nodes and cabin in nodes:
                label = _components(floor)
                if label[entry] != label[cabin]:
                    out.append(
                        Problem(
                            element,
                            f"no elevator path joins entry {entry!r} and cabin {cabin!r} "
                            f"on floor {number}",
                        )
                    )
                backbone = {
                    label[n]
                    for p in floor.paths
                    if p.kind == "backbone"
                    for n in p.nodes
                    if n in label
                }
                if backbone and label[entry] not in backbone:
                    out.append(
                        Problem(
                            element,
                            f"entry {entry!r} on floor {number} is not reachable from the backbone",
                        )
                    )
    return out


def _uncovered(
    a: tuple[float, float], b: tuple[float, float], centres: np.ndarray, radius: float
) -> list[tuple[float, float]]:
    """Parameter intervals [t0, t1] of segment a-b farther than `radius` from every centre."""
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    length2 = dx * dx + dy * dy
    if length2 == 0.0:
        if centres.size and np.min(np.hypot(centres[:, 0] - ax, centres[:, 1] - ay)) <= radius:
            return []
        return [(0.0, 0.0)]
    covered: list[tuple[float, float]] = []
    if centres.size:
        # |a + t d - c|^2 <= r^2  ->  t^2 |d|^2 + 2 t d.(a-c) + |a-c|^2 - r^2 <= 0
        fx, fy = ax - centres[:, 0], ay - centres[:, 1]
        half_b = dx * fx + dy * fy
        c = fx * fx + fy * fy - radius * radius
        disc = half_b * half_b - length2 * c
        hit = disc >= 0
        root = np.sqrt(disc[hit])
        t0 = (-half_b[hit] - root) / length2
        t1 = (-half_b[hit] + root) / length2
        keep = (t1 >= 0) & (t0 <= 1)
        covered = sorted(
            zip(np.maximum(t0[keep], 0).tolist(), np.minimum(t1[keep], 1).tolist(), strict=False)
        )
    gaps = []
    reach = 0.0
    eps = 1e-9
    for lo, hi in covered:
        if lo > reach + eps:
            gaps.append((reach, lo))
        reach = max(reach, hi)
    if reach < 1.0 - eps:
        gaps.append((reach, 1.0))
    return gaps


def _coverage(building: Building, radius: float) -> list[Problem]:
    out: list[Problem] = []
    cabin_nodes: dict[int, set[str]] = {}
    for elevator in building.elevators:
        if elevator.cabin_landmark_clearance >= MIN_CABIN_CLEARANCE_M:
            for number, node_id in elevator.cabins.items():
                cabin_nodes.setdefault(number, set()).add(node_id)
    for floor in building.floors:
        nodes = {n.id: (n.x, n.y) for n in floor.nodes}
        points = [(lm.x, lm.y) for lm in floor.landmarks]
        # A cabin landmark covers its car on every floor it serves.
        points += [nodes[n] for n in cabin_nodes.get(floor.number, ()) if n in nodes]
        centres = np.array(points, dtype=float).reshape(-1, 2)
        for path in floor.paths:
            for a_id, b_id in zip(path.nodes, path.nodes[1:], strict=False):
                if a_id not in nodes or b_id not in nodes:
                    continue
                a, b = nodes[a_id], nodes[b_id]
                for t0, t1 in _uncovered(a, b, centres, radius):
                    p0 = (a[0] + t0 * (b[0] - a[0]), a[1] + t0 * (b[1] - a[1]))
                    p1 = (a[0] + t1 * (b[0] - a[0]), a[1] + t1 * (b[1] - a[1]))
                    gap = math.dist(p0, p1)
                    out.append(
                        Problem(
                            f"floor {floor.number} / path {path.id}",
                            f"stretch {a_id}-{b_id} from ({p0[0]:.2f}, {p0[1]:.2f}) to "
                            f"({p1[0]:.2f}, {p1[1]:.2f}) ({gap:.2f} m) is not within "
                            f"{radius:g} m of any landmark",
                            override=True,
                        )
                    )
    return out


def check_building(data: Any) -> tuple[Building | None, list[Problem]]:
    """Parse plain data as a building and validate it: the building if usable, every problem.

    Structural problems (from the model) name a field path, e.g. `floors.0.landmarks.3.id`.
    """
    try:
        building = Building.model_validate(data)
    except ValidationError as exc:
        return None, [
            Problem(".".join(str(part) for part in err["loc"]) or "building", err["msg"])
            for err in exc.errors(include_url=False)
        ]
    problems = validate(building)
    return (None if blocking(problems) else building), problems


def check_building_text(
    content: bytes, limits: Limits = Limits()
) -> tuple[Building | None, list[Problem]]:
    """`check_building` of a map file's bytes; YAML problems name `line n` or `file`.

    Raises FileRefused for a file over the caps of `limits` (size, aliases, depth, nodes).
    """
    if len(content) > limits.max_file_bytes:
        raise FileRefused(f"the file is larger than {limits.max_file_bytes // MB} MB")
    try:
        text = content.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        return None, [Problem("file", f"not UTF-8 text (byte {exc.start})")]
    try:
        _root, data = parse_yaml(text, limits)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else "file"
        problem = getattr(exc, "problem", None) or str(exc)
        return None, [Problem(where, f"not valid YAML: {problem}")]
    if not isinstance(data, dict):
        return None, [Problem("file", "expected a building mapping")]
    return check_building(data)
