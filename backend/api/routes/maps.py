"""The versioned building map: read, save a new version (validated), versions, schema."""

from typing import Any

from fastapi import APIRouter, HTTPException, status
from pydantic import ValidationError
from sqlalchemy import select

from backend.api.deps import CurrentUser, HubDep, MapEditor, SessionDep
from backend.db.models import MapVersionRow
from backend.schemas.map import MapSave, MapVersion, MapVersionInfo, Problem
from maps.model import Building

router = APIRouter(prefix="/map", tags=["map"])


def check_building(data: dict[str, Any]) -> tuple[Building | None, list[Problem]]:
    """Parse and validate a building; every problem found, each naming its element."""
    try:
        building = Building.model_validate(data)
    except ValidationError as exc:
        return None, [
            Problem(
                element=".".join(str(part) for part in err["loc"]) or "building", message=err["msg"]
            )
            for err in exc.errors()
        ]
    try:
        from maps.validation import validate
    except ImportError:  # pragma: no cover - lands separately
        return building, []
    return building, [Problem(element=p.element, message=p.message) for p in validate(building)]


@router.get("", response_model=MapVersion)
def current_map(session: SessionDep, hub: HubDep, _: CurrentUser) -> MapVersion:
    if hub.map is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, "no map version yet")
    row = session.get(MapVersionRow, hub.map.version)
    return MapVersion.model_validate(row)


@router.put("", response_model=MapVersion, status_code=status.HTTP_201_CREATED)
async def save_map(body: MapSave, hub: HubDep, user: MapEditor) -> MapVersion:
    """Validate and save a new version; robots are pushed it. A failure saves nothing."""
    building, problems = check_building(body.building)
    if building is None or problems:
        raise HTTPException(
            422,
            {"problems": [p.model_dump() for p in problems]},
        )
    row = await hub.call(hub.save_map, building, body.note, user.name)
    return MapVersion.model_validate(row)


@router.get("/versions", response_model=list[MapVersionInfo])
def list_versions(session: SessionDep, _: CurrentUser) -> list[MapVersionInfo]:
    rows = session.execute(
        select(
            MapVersionRow.version,
            MapVersionRow.created_at,
            MapVersionRow.created_by,
            MapVersionRow.note,
        ).order_by(MapVersionRow.version.desc())
    ).all()
    return [MapVersionInfo.model_validate(r._asdict()) for r in rows]


@router.get("/versions/{version}", response_model=MapVersion)
def get_version(version: int, session: SessionDep, _: CurrentUser) -> MapVersion:
    row = session.get(MapVersionRow, version)
    if row is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no map version {version}")
    return MapVersion.model_validate(row)


@router.get("/schema")
def map_schema(_: CurrentUser) -> dict[str, Any]:
    """JSON Schema of the map file (and of `building` in PUT /map)."""
    return Building.model_json_schema()
