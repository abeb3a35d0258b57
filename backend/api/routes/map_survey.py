"""Survey previews and the measurement sheet (paper 3.1): offsets in, positions and residuals out.

`POST /map/survey` solves one floor's measured offsets as the map editor types them;
`POST /map/sheet` does the same for every floor of an uploaded CSV/XLSX sheet and, with
`?apply=true`, saves the measurements and solved positions as a new map version;
`GET /map/sheet` exports the current version's measurements in the same layout.
"""

from __future__ import annotations

import pathlib
import tempfile
from collections import defaultdict
from typing import Annotated, Literal

from fastapi import APIRouter, HTTPException, Query, Request, Response, UploadFile, status
from starlette.concurrency import run_in_threadpool

from backend.api.deps import CurrentUser, HubDep, MapEditor
from backend.api.responses import errors
from backend.api.routes.maps import (
    MAX_UPLOAD_BYTES,
    ForceQuery,
    MapRejected,
    NoteQuery,
    current_building,
    map_limits,
    rejected,
    save_change,
)
from backend.schemas.map import Problem
from backend.schemas.survey import (
    FloorSurvey,
    MovedLandmarkView,
    OffsetSuggestionView,
    Residual,
    SheetFloor,
    SheetMeasurement,
    SheetPreview,
    SheetProblem,
    SurveyReadingsView,
    SurveyRequest,
    SurveySuggestions,
)
from maps import safe_load, sheets
from maps.limits import FileRefused
from maps.model import Building, Floor
from maps.refine import PairStats, suggest
from maps.survey import SolvedFloor, SurveyError, apply_survey, survey_floor

router = APIRouter(prefix="/map", tags=["map"])

SHEET_MEDIA_TYPES = {
    "csv": "text/csv; charset=utf-8",
    "xlsx": "application/vnd.openxmlformats-officedocument.spreadsheetml.sheet",
}
POSITION_DECIMALS = 4  # 0.1 mm, as `SurveyResult.landmarks` stores them


def floor_survey(solved: SolvedFloor) -> FloorSurvey:
    """The REST shape of a solved floor: positions, and each measurement's residual, row and
    flag with the message naming the rows to check (`maps.survey.SolvedFloor.flags`)."""
    flags = {f.index: f for f in solved.flags()}
    index = {id(m): k for k, m in enumerate(solved.measurements)}
    residuals = []
    for m, r in solved.result.residuals:
        k = index[id(m)]
        flag = flags.get(k)
        residuals.append(
            Residual(
                from_id=m.from_id,
                to_id=m.to_id,
                residual_m=round(r, 6),
                outlier=flag is not None and flag.kind == "outlier",
                suspect=flag is not None and flag.kind in ("outlier", "suspect"),
                row=solved.rows[k],
                flag=flag.kind if flag else None,
                message=flag.message if flag else None,
            )
        )
    return FloorSurvey(
        origin_id=solved.origin_id,
        positions={
            lid: (round(x, POSITION_DECIMALS), round(y, POSITION_DECIMALS))
            for lid, (x, y) in sorted(solved.result.positions.items())
        },
        residuals=residuals,
        disconnected=solved.result.disconnected,
        problems=[message for _, message in solved.unfit()],
        residual_limit_m=solved.residual_limit_m,
        sigma_m=round(solved.result.sigma_m, 6),
    )


@router.post("/survey", response_model=FloorSurvey)
def preview_survey(body: SurveyRequest, hub: HubDep, _: MapEditor) -> FloorSurvey:
    """Positions, residuals and flags of one floor's measurements; saves nothing.

    The web editor calls it as the map editor types (`maps.survey`, the solver the CLI and
    every save use). `landmarks` and `origin_landmark` describe the draft floor (default:
    the current map's floor); `rows` are the table's row numbers, named in the flags.
    """
    building = hub.map.building if hub.map is not None else None
    floor = next((f for f in building.floors if f.number == body.floor), None) if building else None
    if "landmarks" in body.model_fields_set or "origin_landmark" in body.model_fields_set:
        base = floor or Floor(number=body.floor, name=f"floor {body.floor}")
        floor = base.model_copy(
            update={
                "landmarks": body.landmarks if body.landmarks is not None else base.landmarks,
                "origin_landmark": body.origin_landmark
                if "origin_landmark" in body.model_fields_set
                else base.origin_landmark,
            }
        )
    if not body.measurements:
        return FloorSurvey(origin_id=body.origin_id, positions={}, residuals=[])
    if body.rows is not None and len(body.rows) != len(body.measurements):
        message = f"{len(body.rows)} row numbers for {len(body.measurements)} measurements"
        raise rejected([Problem(element="rows", message=message)])
    try:
        solved = survey_floor(floor, body.measurements, body.origin_id, rows=body.rows)
    except SurveyError as exc:
        raise rejected([Problem(element="origin_id", message=str(exc))]) from None
    return floor_survey(solved)


# ------------------------------------------------------------ sheets


def _problem(row: int, column: str, message: str, override: bool = False) -> SheetProblem:
    """A sheet problem for display: row 1 is the first row under the header (as the
    editor's table numbers measurements); row 0 is the header (with a column) or the file."""
    if row:
        where = f"row {row}" + (f", column {column}" if column else "")
    else:
        where = f"header row, column {column}" if column else "file"
    return SheetProblem(row=row, column=column, message=message, element=where, override=override)


def survey_sheet(
    building: Building | None, rows: list[sheets.SheetRow]
) -> tuple[dict[int, SolvedFloor], dict[int, list[sheets.SheetRow]], list[SheetProblem]]:
    """Solve each floor of the sheet against `building`; problems name the sheet's rows."""
    by_floor: dict[int, list[sheets.SheetRow]] = defaultdict(list)
    for row in rows:
        by_floor[row.floor].append(row)
    floors = {f.number: f for f in building.floors} if building is not None else {}
    solved: dict[int, SolvedFloor] = {}
    problems: list[SheetProblem] = []
    for number, floor_rows in sorted(by_floor.items()):
        orientations = {
            r.measurement.to_id: r.orientation for r in floor_rows if r.orientation is not None
        }
        try:
            solved[number] = survey_floor(
                floors.get(number),
                [r.measurement for r in floor_rows],
                orientations=orientations,
                rows=[r.row for r in floor_rows],
            )
        except SurveyError as exc:
            problems.append(_problem(floor_rows[0].row, "floor", str(exc)))
    return solved, dict(by_floor), problems


def sheet_preview(
    solved: dict[int, SolvedFloor], by_floor: dict[int, list[sheets.SheetRow]]
) -> SheetPreview:
    floors: dict[int, SheetFloor] = {}
    for number, floor in solved.items():
        rows = by_floor[number]
        survey = floor_survey(floor)
        floors[number] = SheetFloor(
            **survey.model_dump(),
            measurements=[
                SheetMeasurement(**r.measurement.model_dump(), orientation=r.orientation, row=r.row)
                for r in rows
            ],
        )
    return SheetPreview(floors=floors)


def merge_sheet(
    building: Building, rows: list[sheets.SheetRow], force: bool = False
) -> SheetPreview:
    """Put the sheet's measurements and solved positions into `building` (in place).

    Raises MapRejected, naming sheet rows, for a floor the map lacks, and (unless `force`)
    an outlier or a landmark no chain of measurements links to its floor's origin.
    """
    solved, by_floor, problems = survey_sheet(building, rows)
    floors = {f.number: f for f in building.floors}
    for number, floor_rows in sorted(by_floor.items()):
        if number not in floors:
            message = f"floor {number} is not in the map; add it first"
            problems.append(_problem(floor_rows[0].row, "floor", message))
    if not force:
        problems += [
            _problem(floor.rows[k], "", message, override=True)
            for floor in solved.values()
            for k, message in floor.unfit()
        ]
    if problems:
        raise MapRejected(problems)
    for number, floor in solved.items():
        apply_survey(floors[number], floor)
    return sheet_preview(solved, by_floor)


async def _read_upload(file: UploadFile) -> bytes:
    limit_mb = MAX_UPLOAD_BYTES // (1024 * 1024)
    too_large = HTTPException(
        413,
        {"message": f"the sheet is larger than {limit_mb} MB; split it by floor"},
    )
    if file.size is not None and file.size > MAX_UPLOAD_BYTES:
        raise too_large
    content = await file.read(MAX_UPLOAD_BYTES + 1)
    if len(content) > MAX_UPLOAD_BYTES:
        raise too_large
    return content


@router.post("/sheet", response_model=SheetPreview, responses=errors(404, 413))
async def import_sheet(
    request: Request,
    file: UploadFile,
    hub: HubDep,
    user: MapEditor,
    response: Response,
    apply: bool = False,
    note: NoteQuery = "",
    force: ForceQuery = False,
) -> SheetPreview:
    """Positions and residuals per floor of a measurement sheet; `?apply=true` also saves them.

    Applying replaces each sheet floor's measurements with the sheet's and sets the solved
    positions (adding landmarks the map lacks); it is refused, saving nothing, when a row is
    bad, a floor is not in the map, a measurement is an outlier or the map does not validate
    (outliers and other problems marked `override` are saved past with `force=true`).
    """
    content = await _read_upload(file)
    filename = file.filename or ""
    try:
        rows = await run_in_threadpool(
            safe_load.read_sheet_upload, content, filename, map_limits(request)
        )
    except sheets.SheetError as exc:
        raise rejected([_problem(p.row, p.column, p.message) for p in exc.problems]) from None
    except FileRefused as exc:
        raise rejected([_problem(0, "", exc.message)]) from None
    if not apply:
        building = hub.map.building if hub.map is not None else None
        solved, by_floor, problems = await run_in_threadpool(survey_sheet, building, rows)
        if problems:
            raise rejected(problems)
        return sheet_preview(solved, by_floor)

    current_building(hub)  # 404 before any work when there is no map yet
    previews: list[SheetPreview] = []

    def change(building: Building) -> Building:
        previews.append(merge_sheet(building, rows, force))
        return building

    saved = await save_change(hub, change, note or f"sheet {filename}".strip(), user.name, force)
    response.status_code = status.HTTP_201_CREATED
    return previews[-1].model_copy(update={"version": saved.version})


@router.get("/survey/readings", response_model=SurveyReadingsView)
async def survey_readings(
    hub: HubDep, _: MapEditor, version: Annotated[int | None, Query(ge=1)] = None
) -> SurveyReadingsView:
    """Offsets robots read between landmarks while they drove, per landmark pair and robot
    (n, mean, SD), on map `version` (default the current one); kept in memory since the
    server started. `labfleet map refine MAP THIS.json` turns them into suggestions."""
    map_version, rows = await hub.call(hub.survey_rows, version)
    return SurveyReadingsView.model_validate({"map_version": map_version, "pairs": rows})


@router.get("/survey/suggestions", response_model=SurveySuggestions)
async def survey_suggestions(
    hub: HubDep,
    _: MapEditor,
    threshold_m: Annotated[float, Query(gt=0, le=5)] = 0.05,
    min_readings: Annotated[int, Query(ge=1, le=100_000)] = 10,
    min_robots: Annotated[int, Query(ge=1, le=100)] = 2,
) -> SurveySuggestions:
    """Moved landmarks and offset corrections the robots' readings on the current map
    support (`maps.refine`, as `labfleet map refine`): the map editor's Suggestions tab."""
    map_version, rows = await hub.call(hub.survey_rows, None)
    current = hub.map
    if current is None or map_version != current.version:
        return SurveySuggestions(map_version=map_version, moved=[], offsets=[])
    found = suggest(
        current.index, [PairStats.from_dict(r) for r in rows], threshold_m, min_readings, min_robots
    )
    return SurveySuggestions(
        map_version=map_version,
        moved=[
            MovedLandmarkView(
                floor=m.floor,
                landmark_id=m.landmark_id,
                map_x=m.map_x,
                map_y=m.map_y,
                x=m.x,
                y=m.y,
                moved_m=m.moved_m,
                n=m.n,
                robots=list(m.robots),
                neighbours=list(m.neighbours),
            )
            for m in found.moved
        ],
        offsets=[
            OffsetSuggestionView(
                floor=o.floor,
                from_id=o.from_id,
                to_id=o.to_id,
                map_dx=o.map_dx,
                map_dy=o.map_dy,
                mean_dx=o.evidence.mean_dx,
                mean_dy=o.evidence.mean_dy,
                sd_dx=o.evidence.sd_dx,
                sd_dy=o.evidence.sd_dy,
                n=o.evidence.n,
                robots=list(o.evidence.robots),
                disagreement_m=o.disagreement_m,
            )
            for o in found.offsets
        ],
    )


@router.get(
    "/sheet",
    response_class=Response,
    responses={
        200: {"content": {media: {} for media in SHEET_MEDIA_TYPES.values()}},
        **errors(404),
    },
)
def export_sheet(
    hub: HubDep,
    _: CurrentUser,
    sheet_format: Annotated[Literal["csv", "xlsx"], Query(alias="format")] = "csv",
) -> Response:
    """The current version's measurements in the sheet layout (as a download)."""
    version, building = current_building(hub)
    rows = sheets.rows_from_building(building)
    with tempfile.TemporaryDirectory(prefix="labfleet-sheet-") as folder:
        path = pathlib.Path(folder) / f"measurements.{sheet_format}"
        sheets.write_sheet(rows, path)
        content = path.read_bytes()
    return Response(
        content,
        media_type=SHEET_MEDIA_TYPES[sheet_format],
        headers={
            "Content-Disposition": f'attachment; filename="labfleet-map-v{version}.{sheet_format}"'
        },
    )
