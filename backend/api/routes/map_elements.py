"""Edit one element of the map: floors, landmarks, measurements, nodes, paths, stations, doors,
elevators. Each call makes a new map version after validation (`routes.maps.save_change`).

PUT creates or replaces the element named by the path (the body's id must match it); DELETE
removes it. A change that leaves a dangling reference (a path through a deleted node, a
measurement of a deleted landmark) is refused with every problem, so remove the references
first or send the whole building with PUT /map.
"""

from __future__ import annotations

from typing import Annotated, Literal, Protocol

from fastapi import APIRouter, Body, status

from backend.api.deps import HubDep, MapEditor
from backend.api.params import MapNumber
from backend.api.responses import errors
from backend.api.routes.maps import (
    Change,
    ForceQuery,
    MapElementMissing,
    MapRejected,
    NoteQuery,
    save_change,
)
from backend.schemas.map import MapVersion, Problem
from maps.model import Building, Door, Elevator, Floor, Landmark, Measurement, Node, Path, Station
from maps.survey import apply_survey, survey_floor

router = APIRouter(prefix="/map", tags=["map"], responses=errors(404))

FloorList = Literal["landmarks", "nodes", "paths", "stations", "doors"]


class _Identified(Protocol):
    @property
    def id(self) -> int | str: ...


def find_floor(building: Building, number: int) -> Floor:
    """The floor numbered `number`; raises MapElementMissing."""
    for floor in building.floors:
        if floor.number == number:
            return floor
    raise MapElementMissing(f"no floor {number}")


def _same_id(what: str, path_id: int | str, body_id: int | str) -> None:
    if path_id != body_id:
        raise MapRejected(
            [Problem(element=f"{what} {path_id}", message=f"the body's id {body_id!r} differs")]
        )


def put_in_floor(
    number: int, kind: FloorList, element_id: int | str, element: _Identified
) -> Change:
    """A change: create or replace the floor's element with that id."""
    what = kind.removesuffix("s")

    def change(building: Building) -> Building:
        _same_id(what, element_id, element.id)
        items: list[_Identified] = getattr(find_floor(building, number), kind)
        for k, item in enumerate(items):
            if item.id == element_id:
                items[k] = element
                break
        else:
            items.append(element)
        return building

    return change


def delete_from_floor(number: int, kind: FloorList, element_id: int | str) -> Change:
    """A change: remove the floor's element with that id."""

    def change(building: Building) -> Building:
        floor = find_floor(building, number)
        items: list[_Identified] = getattr(floor, kind)
        kept = [item for item in items if item.id != element_id]
        if len(kept) == len(items):
            raise MapElementMissing(f"floor {number} has no {kind.removesuffix('s')} {element_id}")
        setattr(floor, kind, kept)
        return building

    return change


# ------------------------------------------------------------ floors


@router.put("/floors/{number}", response_model=MapVersion, status_code=status.HTTP_201_CREATED)
async def put_floor(
    number: MapNumber,
    body: Floor,
    hub: HubDep,
    user: MapEditor,
    note: NoteQuery = "",
    force: ForceQuery = False,
) -> MapVersion:
    """Create or replace a whole floor (with its landmarks, nodes, paths, ...)."""

    def change(building: Building) -> Building:
        _same_id("floor", number, body.number)
        if any(f.number == number for f in building.floors):
            building.floors = [body if f.number == number else f for f in building.floors]
        else:
            building.floors.append(body)
        return building

    return await save_change(hub, change, note, user.name, force)


@router.delete("/floors/{number}", response_model=MapVersion)
async def delete_floor(
    number: MapNumber,
    hub: HubDep,
    user: MapEditor,
    note: NoteQuery = "",
    force: ForceQuery = False,
) -> MapVersion:
    """Remove a floor (refused while an elevator still serves it)."""

    def change(building: Building) -> Building:
        find_floor(building, number)
        building.floors = [f for f in building.floors if f.number != number]
        return building

    return await save_change(hub, change, note, user.name, force)


# ------------------------------------------------------------ landmarks and measurements


@router.put(
    "/floors/{number}/landmarks/{landmark_id}",
    response_model=MapVersion,
    status_code=status.HTTP_201_CREATED,
)
async def put_landmark(
    number: MapNumber,
    landmark_id: MapNumber,
    body: Landmark,
    hub: HubDep,
    user: MapEditor,
    note: NoteQuery = "",
    force: ForceQuery = False,
) -> MapVersion:
    """Create or replace a ceiling landmark; its StarGazer ID must be unique in the building."""
    change = put_in_floor(number, "landmarks", landmark_id, body)
    return await save_change(hub, change, note, user.name, force)


@router.delete("/floors/{number}/landmarks/{landmark_id}", response_model=MapVersion)
async def delete_landmark(
    number: MapNumber,
    landmark_id: MapNumber,
    hub: HubDep,
    user: MapEditor,
    note: NoteQuery = "",
    force: ForceQuery = False,
) -> MapVersion:
    change = delete_from_floor(number, "landmarks", landmark_id)
    return await save_change(hub, change, note, user.name, force)


@router.put(
    "/floors/{number}/measurements",
    response_model=MapVersion,
    status_code=status.HTTP_201_CREATED,
)
async def put_measurements(
    number: MapNumber,
    body: Annotated[list[Measurement], Body(max_length=20_000)],
    hub: HubDep,
    user: MapEditor,
    note: NoteQuery = "",
    force: ForceQuery = False,
    solve: bool = False,
) -> MapVersion:
    """Replace the floor's measured offsets; `?solve=true` also sets the solved positions
    (refused when a measurement does not fit, unless `force=true`)."""

    def change(building: Building) -> Building:
        floor = find_floor(building, number)
        if not solve or not body:
            floor.measurements = list(body)
            return building
        solved = survey_floor(floor, body)
        issues = solved.unfit()
        if issues and not force:
            raise MapRejected(
                [
                    Problem(
                        element=f"floor {number} / measurement {k + 1}",
                        message=message,
                        override=True,
                    )
                    for k, message in issues
                ]
            )
        apply_survey(floor, solved)
        return building

    return await save_change(hub, change, note, user.name, force)


# ------------------------------------------------------------ nodes, paths, stations, doors


@router.put(
    "/floors/{number}/nodes/{node_id}",
    response_model=MapVersion,
    status_code=status.HTTP_201_CREATED,
)
async def put_node(
    number: MapNumber,
    node_id: str,
    body: Node,
    hub: HubDep,
    user: MapEditor,
    note: NoteQuery = "",
    force: ForceQuery = False,
) -> MapVersion:
    """Create or replace a key point (backbone key point, station point, entry point, ...)."""
    return await save_change(
        hub, put_in_floor(number, "nodes", node_id, body), note, user.name, force
    )


@router.delete("/floors/{number}/nodes/{node_id}", response_model=MapVersion)
async def delete_node(
    number: MapNumber,
    node_id: str,
    hub: HubDep,
    user: MapEditor,
    note: NoteQuery = "",
    force: ForceQuery = False,
) -> MapVersion:
    return await save_change(
        hub, delete_from_floor(number, "nodes", node_id), note, user.name, force
    )


@router.put(
    "/floors/{number}/paths/{path_id}",
    response_model=MapVersion,
    status_code=status.HTTP_201_CREATED,
)
async def put_path(
    number: MapNumber,
    path_id: str,
    body: Path,
    hub: HubDep,
    user: MapEditor,
    note: NoteQuery = "",
    force: ForceQuery = False,
) -> MapVersion:
    """Create or replace a backbone, subpath or elevator path."""
    return await save_change(
        hub, put_in_floor(number, "paths", path_id, body), note, user.name, force
    )


@router.delete("/floors/{number}/paths/{path_id}", response_model=MapVersion)
async def delete_path(
    number: MapNumber,
    path_id: str,
    hub: HubDep,
    user: MapEditor,
    note: NoteQuery = "",
    force: ForceQuery = False,
) -> MapVersion:
    return await save_change(
        hub, delete_from_floor(number, "paths", path_id), note, user.name, force
    )


@router.put(
    "/floors/{number}/stations/{station_id}",
    response_model=MapVersion,
    status_code=status.HTTP_201_CREATED,
)
async def put_station(
    number: MapNumber,
    station_id: str,
    body: Station,
    hub: HubDep,
    user: MapEditor,
    note: NoteQuery = "",
    force: ForceQuery = False,
) -> MapVersion:
    """Create or replace a station (lab, grasp, place or charger) on one of the floor's nodes."""
    change = put_in_floor(number, "stations", station_id, body)
    return await save_change(hub, change, note, user.name, force)


@router.delete("/floors/{number}/stations/{station_id}", response_model=MapVersion)
async def delete_station(
    number: MapNumber,
    station_id: str,
    hub: HubDep,
    user: MapEditor,
    note: NoteQuery = "",
    force: ForceQuery = False,
) -> MapVersion:
    change = delete_from_floor(number, "stations", station_id)
    return await save_change(hub, change, note, user.name, force)


@router.put(
    "/floors/{number}/doors/{door_id}",
    response_model=MapVersion,
    status_code=status.HTTP_201_CREATED,
)
async def put_door(
    number: MapNumber,
    door_id: str,
    body: Door,
    hub: HubDep,
    user: MapEditor,
    note: NoteQuery = "",
    force: ForceQuery = False,
) -> MapVersion:
    """Create or replace an automatic door on a stretch of one of the floor's paths."""
    return await save_change(
        hub, put_in_floor(number, "doors", door_id, body), note, user.name, force
    )


@router.delete("/floors/{number}/doors/{door_id}", response_model=MapVersion)
async def delete_door(
    number: MapNumber,
    door_id: str,
    hub: HubDep,
    user: MapEditor,
    note: NoteQuery = "",
    force: ForceQuery = False,
) -> MapVersion:
    return await save_change(
        hub, delete_from_floor(number, "doors", door_id), note, user.name, force
    )


# ------------------------------------------------------------ elevators


@router.put(
    "/elevators/{elevator_id}", response_model=MapVersion, status_code=status.HTTP_201_CREATED
)
async def put_elevator(
    elevator_id: str,
    body: Elevator,
    hub: HubDep,
    user: MapEditor,
    note: NoteQuery = "",
    force: ForceQuery = False,
) -> MapVersion:
    """Create or replace an elevator (entry and cabin node per served floor, cabin landmark)."""

    def change(building: Building) -> Building:
        _same_id("elevator", elevator_id, body.id)
        if any(e.id == elevator_id for e in building.elevators):
            building.elevators = [body if e.id == elevator_id else e for e in building.elevators]
        else:
            building.elevators.append(body)
        return building

    return await save_change(hub, change, note, user.name, force)


@router.delete("/elevators/{elevator_id}", response_model=MapVersion)
async def delete_elevator(
    elevator_id: str,
    hub: HubDep,
    user: MapEditor,
    note: NoteQuery = "",
    force: ForceQuery = False,
) -> MapVersion:
    def change(building: Building) -> Building:
        kept = [e for e in building.elevators if e.id != elevator_id]
        if len(kept) == len(building.elevators):
            raise MapElementMissing(f"no elevator {elevator_id}")
        building.elevators = kept
        return building

    return await save_change(hub, change, note, user.name, force)
