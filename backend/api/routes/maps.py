"""The versioned building map: read, save a new version (validated), versions, schema, YAML.

Every route that changes the map goes through `save_change`: it copies the current building,
applies one change, validates the result and saves it as a new version, all on the hub's
owner task (so two editors cannot overwrite each other's change), or saves nothing and
answers 422 with every problem.

A map whose only problems are ones a map editor may accept (survey measurements that do not
fit, stretches out of landmark view: `override` in the 422) is saved with `force=true`; the
version records who forced it and each problem overridden (issue 19).
"""

from collections.abc import Callable, Sequence
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Query, Request, Response, status
from pydantic import BaseModel
from sqlalchemy import select
from starlette.concurrency import run_in_threadpool

from backend.api.deps import CurrentUser, HubDep, MapEditor, SessionDep
from backend.api.params import Id
from backend.api.responses import errors
from backend.db.models import MapVersionRow
from backend.fleet.hub import FleetHub, MapUnchanged
from backend.schemas import Text
from backend.schemas.map import MapSave, MapVersion, MapVersionInfo, Problem
from maps import safe_load
from maps import validation as maps_validation
from maps.io import dump_building_yaml
from maps.limits import FileRefused, Limits
from maps.model import Building

router = APIRouter(prefix="/map", tags=["map"])

MAX_UPLOAD_BYTES = Limits.max_file_bytes
NoteQuery = Annotated[Text, Query(max_length=2000, description="why this version was saved")]
ForceQuery = Annotated[
    bool,
    Query(
        description="save although the map has problems marked `override` (survey "
        "measurements that do not fit, stretches out of landmark view); the version records "
        "who forced it and what. Problems without `override` are never saved past."
    ),
]
Change = Callable[[Building], Building]


class MapRejected(ValueError):
    """A change that would make an unusable map; `problems` names each. Nothing is saved."""

    def __init__(self, problems: Sequence[BaseModel]) -> None:
        self.problems = list(problems)
        super().__init__(f"{len(self.problems)} problem(s)")


class MapElementMissing(LookupError):
    """A change names a floor or element the current map does not have."""


def check_building(data: dict[str, Any]) -> tuple[Building | None, list[Problem]]:
    """Parse and validate a building; every problem found, each naming its element.

    In this process: for a building the server built itself (a copy with one change).
    Uploads go through `maps.safe_load`, in a worker.
    """
    building, problems = maps_validation.check_building(data)
    return building, problems_of(problems)


def problems_of(problems: Sequence[maps_validation.Problem]) -> list[Problem]:
    """The REST shape of map validation's problems."""
    return [Problem(element=p.element, message=p.message, override=p.override) for p in problems]


def map_limits(request: Request) -> Limits:
    """The caps on one uploaded map file or sheet (`LABFLEET_MAP_*`)."""
    return request.app.state.settings.map_limits()


def refused(exc: FileRefused) -> HTTPException:
    """The 422 answer for a file over a cap of `maps.limits` (nothing was read)."""
    return rejected([Problem(element=exc.element, message=exc.message)])


def overrides_of(building: Building | None, problems: Sequence[Problem], force: bool) -> list[str]:
    """The problems a save goes past (`element: message`); raises MapRejected unless the
    building is usable and every problem may be overridden and `force` is given."""
    if building is None or (problems and not force):
        raise MapRejected(problems)
    return [f"{p.element}: {p.message}" for p in problems]


def _apply_and_save(
    hub: FleetHub, change: Change, note: str, by: str, force: bool
) -> MapVersionRow:
    """Copy the current building, apply `change`, validate, save (runs on the owner task)."""
    if hub.map is None:
        raise MapElementMissing("no map version yet")
    draft = change(hub.map.building.model_copy(deep=True))
    building, problems = check_building(draft.model_dump(mode="json"))
    overrides = overrides_of(building, problems, force)
    assert building is not None  # overrides_of refused it otherwise
    return hub.save_map(building, note, by, overrides)


def rejected(problems: Sequence[BaseModel]) -> HTTPException:
    """The 422 answer that lists every problem; `override` is given only where it is true
    (a problem `force=true` saves past), so older clients see the shape they knew."""
    return HTTPException(422, {"problems": [p.model_dump(exclude_defaults=True) for p in problems]})


async def save_change(
    hub: FleetHub, change: Change, note: str, by: str, force: bool = False
) -> MapVersion:
    """Save the current building with `change` applied as a new version; 422/404 saves
    nothing, and a change that changes nothing answers the current version. `force` saves
    past problems marked `override`."""
    try:
        row = await hub.call(_apply_and_save, hub, change, note, by, force)
    except MapRejected as exc:
        raise rejected(exc.problems) from None
    except MapElementMissing as exc:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(exc)) from None
    except MapUnchanged as exc:
        return await _stored_version(hub, exc.version)
    return MapVersion.model_validate(row)


async def save_building(
    hub: FleetHub,
    building: Building | None,
    problems: Sequence[Problem],
    save: tuple[str, str, bool],
    response: Response,
) -> MapVersion:
    """Save `building` as a new version (201), or answer the current one (200) when it is
    the same building: saving twice makes no second version. `save` is (note, by, force);
    422 when `building` is unusable or has problems and `force` is not given."""
    note, by, force = save
    try:
        overrides = overrides_of(building, problems, force)
    except MapRejected as exc:
        raise rejected(exc.problems) from None
    assert building is not None  # overrides_of refused it otherwise
    try:
        row = await hub.call(hub.save_map, building, note, by, overrides)
    except MapUnchanged as exc:
        response.status_code = status.HTTP_200_OK
        return await _stored_version(hub, exc.version)
    return MapVersion.model_validate(row)


async def _stored_version(hub: FleetHub, version: int) -> MapVersion:
    def read() -> MapVersion:
        with hub.sessions() as session:
            return MapVersion.model_validate(session.get(MapVersionRow, version))

    return await run_in_threadpool(read)


def current_building(hub: FleetHub) -> tuple[int, Building]:
    """The current version number and building (404 when there is none yet)."""
    if hub.map is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, "no map version yet")
    return hub.map.version, hub.map.building


@router.get("", response_model=MapVersion, responses=errors(404))
def current_map(session: SessionDep, hub: HubDep, _: CurrentUser) -> MapVersion:
    version, _building = current_building(hub)
    row = session.get(MapVersionRow, version)
    return MapVersion.model_validate(row)


UNCHANGED = {200: {"model": MapVersion, "description": "the same building: the current version"}}


@router.put("", response_model=MapVersion, status_code=status.HTTP_201_CREATED, responses=UNCHANGED)
async def save_map(
    request: Request,
    response: Response,
    body: MapSave,
    hub: HubDep,
    user: MapEditor,
    force: ForceQuery = False,
) -> MapVersion:
    """Validate and save a new version (201); robots are pushed it. A failure saves
    nothing (422 naming every problem; those marked `override` are saved past with
    `force=true`); the current building again saves nothing either (200, the current
    version)."""
    try:
        building, problems = await run_in_threadpool(
            safe_load.check_building_data, body.building, map_limits(request)
        )
    except FileRefused as exc:
        raise refused(exc) from None
    return await save_building(
        hub, building, problems_of(problems), (body.note, user.name, force), response
    )


@router.get("/versions", response_model=list[MapVersionInfo])
def list_versions(session: SessionDep, _: CurrentUser) -> list[MapVersionInfo]:
    rows = session.execute(
        select(
            MapVersionRow.version,
            MapVersionRow.created_at,
            MapVersionRow.created_by,
            MapVersionRow.note,
            MapVersionRow.forced_by,
            MapVersionRow.overrides,
        ).order_by(MapVersionRow.version.desc())
    ).all()
    return [MapVersionInfo.model_validate(r._asdict()) for r in rows]


@router.get("/versions/{version}", response_model=MapVersion, responses=errors(404))
def get_version(version: Id, session: SessionDep, _: CurrentUser) -> MapVersion:
    row = session.get(MapVersionRow, version)
    if row is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no map version {version}")
    return MapVersion.model_validate(row)


@router.get("/schema")
def map_schema(_: CurrentUser) -> dict[str, Any]:
    """JSON Schema of the map file (and of `building` in PUT /map)."""
    return Building.model_json_schema()


@router.get(
    "/export.yaml",
    response_class=Response,
    responses={200: {"content": {"application/yaml": {}}}, **errors(404)},
)
def export_yaml(hub: HubDep, _: CurrentUser) -> Response:
    """The current building as a map file (the format of `maps/buildings/*.yaml`)."""
    version, building = current_building(hub)
    return Response(
        dump_building_yaml(building),
        media_type="application/yaml",
        headers={"Content-Disposition": f'attachment; filename="labfleet-map-v{version}.yaml"'},
    )


async def _upload_bytes(request: Request) -> bytes:
    """The map file of an import: the multipart field `file`, or the request body itself."""
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > MAX_UPLOAD_BYTES + 4096:
        raise _too_large()
    if request.headers.get("content-type", "").startswith("multipart/form-data"):
        form = await request.form()
        upload = form.get("file")
        if upload is None or isinstance(upload, str):
            raise rejected([Problem(element="file", message="multipart field 'file' is missing")])
        content = await upload.read(MAX_UPLOAD_BYTES + 1)
    else:
        content = await request.body()
    if len(content) > MAX_UPLOAD_BYTES:
        raise _too_large()
    return content


def _too_large() -> HTTPException:
    return HTTPException(
        413,
        {"message": f"the file is larger than {MAX_UPLOAD_BYTES // (1024 * 1024)} MB"},
    )


@router.post(
    "/import",
    response_model=MapVersion,
    status_code=status.HTTP_201_CREATED,
    responses={**errors(413), **UNCHANGED},
    openapi_extra={
        "requestBody": {
            "content": {
                "application/yaml": {"schema": {"type": "string"}},
                "multipart/form-data": {
                    "schema": {
                        "type": "object",
                        "properties": {"file": {"type": "string", "format": "binary"}},
                    }
                },
            }
        }
    },
)
async def import_yaml(
    request: Request,
    response: Response,
    hub: HubDep,
    user: MapEditor,
    note: NoteQuery = "",
    force: ForceQuery = False,
) -> MapVersion:
    """Replace the whole building with a map file (YAML body or multipart `file`).

    The file is read in a worker with a time and memory limit; YAML aliases are refused.
    """
    content = await _upload_bytes(request)
    try:
        building, problems = await run_in_threadpool(
            safe_load.check_building_upload, content, map_limits(request)
        )
    except FileRefused as exc:
        raise refused(exc) from None
    return await save_building(
        hub, building, problems_of(problems), (note or "YAML import", user.name, force), response
    )
