"""Stations of the current map (what a job may name as source or destination)."""

from fastapi import APIRouter

from backend.api.deps import CurrentUser, HubDep
from backend.api.params import MapNumber
from backend.schemas.map import Station

router = APIRouter(prefix="/stations", tags=["stations"])


@router.get("", response_model=list[Station])
def list_stations(hub: HubDep, _: CurrentUser, floor: MapNumber | None = None) -> list[Station]:
    if hub.map is None:
        return []
    return [
        Station(id=s.id, name=s.name, floor=f.number, kind=s.kind, node=s.node)
        for f in hub.map.building.floors
        if floor is None or f.number == floor
        for s in f.stations
    ]
