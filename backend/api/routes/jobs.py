"""Transport jobs: submit (idempotent), list, read with history, cancel."""

import csv
import io
import re
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Annotated, Any

from fastapi import (
    APIRouter,
    Depends,
    Header,
    HTTPException,
    Path,
    Query,
    Request,
    Response,
    status,
)
from fastapi.responses import StreamingResponse
from pydantic import TypeAdapter
from sqlalchemy import ColumnElement, Select, or_, select
from sqlalchemy.orm import selectinload
from starlette.concurrency import run_in_threadpool

from backend.api.deps import CurrentUser, HubDep, Operator, SessionDep, Settled
from backend.api.params import INT64_MAX, Id, Offset, Timestamp, comma_list
from backend.api.responses import errors
from backend.db.models import JobEventRow, JobRow
from backend.fleet.hub import Conflict, JobRejected, NotFound
from backend.schemas import Text
from backend.schemas.job import Job, JobCreate, JobRoute, RouteLeg
from backend.states import JobStatus
from maps.routing import DriveLeg, NoRoute

router = APIRouter(prefix="/jobs", tags=["jobs"])
JOBS = JobRow.__table__
EVENTS = JobEventRow.__table__
JOB_PAGE = TypeAdapter(list[Job])


@router.post("", response_model=Job, status_code=status.HTTP_201_CREATED)
async def create_job(
    body: JobCreate,
    hub: HubDep,
    user: Operator,
    request: Request,
    response: Response,
    idempotency_key: Annotated[Text | None, Header(max_length=256)] = None,
) -> Job:
    """Queue a job; the same `Idempotency-Key` returns the same job (200), never a second.

    Answered once the job is written: an acknowledged job is never lost.
    """
    if idempotency_key and hub.jobs.by_idempotency_key(idempotency_key) is None:
        # The hub remembers a day of keys; the database has them all.
        known = await run_in_threadpool(_job_id_by_key, request, idempotency_key)
        if known is not None:
            response.status_code = status.HTTP_200_OK
            return _same_request(await _job(request, hub, known), body, idempotency_key)
    try:
        job_id, created = await hub.call(hub.create_job, body, user.name, idempotency_key)
    except JobRejected as exc:
        raise HTTPException(
            422,
            [{"loc": ["body", exc.field], "msg": exc.message, "type": "value_error"}],
        ) from None
    job = await _job(request, hub, job_id)
    if not created:
        response.status_code = status.HTTP_200_OK
        return _same_request(job, body, idempotency_key or "")
    return job


def _same_request(job: Job, body: JobCreate, key: str) -> Job:
    """The job made with `key`, if `body` asks for that same job; else 422 naming the key."""
    differ = [name for name in JobCreate.model_fields if getattr(job, name) != getattr(body, name)]
    if differ:
        raise HTTPException(
            422,
            [
                {
                    "loc": ["header", "Idempotency-Key"],
                    "msg": f"Idempotency-Key {key!r} was used for job {job.id} with another "
                    f"body (different {', '.join(differ)}); use a new key for a new job",
                    "type": "value_error",
                }
            ],
        )
    return job


def _job_id_by_key(request: Request, key: str) -> int | None:
    with request.app.state.sessions() as session:
        return session.scalar(select(JobRow.id).where(JobRow.idempotency_key == key))


def _job_row(request: Request, job_id: int) -> Job | None:
    with request.app.state.sessions() as session:
        row = session.get(JobRow, job_id, options=[selectinload(JobRow.events)])
        return Job.model_validate(row) if row is not None else None


async def _job(request: Request, hub: HubDep, job_id: int) -> Job:
    """The job as the hub holds it, or as the database has it (ended long ago)."""
    job = hub.job_view(job_id)
    if job is None:
        job = await run_in_threadpool(_job_row, request, job_id)
    if job is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no job {job_id}")
    return job


@dataclass(frozen=True)
class JobFilter:
    """The filters of the jobs list, shared by the JSON pages and the CSV export."""

    statuses: list[str]
    robot_id: str | None
    external_ref: str | None
    station: str | None
    created_by: str | None
    created_after: datetime | None
    created_before: datetime | None
    q: str | None

    def where(self, query: Select[Any]) -> Select[Any]:
        """`query` (over the jobs table) narrowed to the jobs this filter keeps."""
        if self.statuses:
            query = query.where(JOBS.c.status.in_(self.statuses))
        if self.robot_id:
            query = query.where(JOBS.c.robot_id == self.robot_id)
        if self.external_ref is not None:
            query = query.where(JOBS.c.external_ref == self.external_ref)
        if self.station is not None:
            query = query.where(
                or_(JOBS.c.source == self.station, JOBS.c.destination == self.station)
            )
        if self.created_by is not None:
            query = query.where(JOBS.c.created_by == self.created_by)
        if self.created_after is not None:
            query = query.where(JOBS.c.created_at >= self.created_after)  # no zone: UTC
        if self.created_before is not None:
            query = query.where(JOBS.c.created_at < self.created_before)
        if self.q:
            query = query.where(_search(self.q))
        return query


def _search(text: str) -> ColumnElement[bool]:
    """Jobs whose id is `text` (a number, '#12' too), or whose external_ref or note contains
    it (case-insensitive; % and _ are literal characters, not wildcards)."""
    pattern = "%" + re.sub(r"([\\%_])", r"\\\1", text) + "%"
    found: list[ColumnElement[bool]] = [
        JOBS.c.external_ref.ilike(pattern, escape="\\"),
        JOBS.c.note.ilike(pattern, escape="\\"),
    ]
    number = text.removeprefix("#").strip()
    if number.isdigit() and int(number) <= INT64_MAX:
        found.append(JOBS.c.id == int(number))
    return or_(*found)


async def job_filter(
    status_filter: Annotated[
        str | None, Query(alias="status", description="comma-separated, e.g. queued,running")
    ] = None,
    robot_id: Annotated[Text | None, Query(max_length=32)] = None,
    external_ref: Annotated[
        Text | None, Query(max_length=256, description="only jobs with this external_ref")
    ] = None,
    station: Annotated[
        Text | None, Query(max_length=64, description="jobs from or to this station")
    ] = None,
    created_by: Annotated[Text | None, Query(max_length=128)] = None,
    created_after: Annotated[Timestamp | None, Query(description="created at or after")] = None,
    created_before: Annotated[Timestamp | None, Query(description="created before")] = None,
    q: Annotated[
        Text | None,
        Query(
            max_length=256,
            description="search: the job id, or text in its external_ref or note",
        ),
    ] = None,
) -> JobFilter:
    wanted = comma_list(status_filter, JobStatus.__members__, "status")
    return JobFilter(
        statuses=wanted,
        robot_id=robot_id or None,
        external_ref=external_ref,
        station=station,
        created_by=created_by,
        created_after=created_after,
        created_before=created_before,
        q=q.strip() if q and q.strip() else None,
    )


JobFilterDep = Annotated[JobFilter, Depends(job_filter)]


@router.get(
    "",
    response_model=list[Job],
    responses={
        200: {
            "headers": {
                "X-Next-Cursor": {
                    "description": "on a full page: the `cursor` of the next page",
                    "schema": {"type": "string"},
                }
            }
        }
    },
)
def list_jobs(
    _settled: Settled,
    session: SessionDep,
    hub: HubDep,
    _: CurrentUser,
    found: JobFilterDep,
    cursor: Annotated[
        Id | None,
        Query(description="the `X-Next-Cursor` of the page before: the page after it"),
    ] = None,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    offset: Annotated[Offset, Query()] = 0,
) -> Response:
    """Jobs, newest first, each with its history.

    A full page carries `X-Next-Cursor`; pass it as `cursor` (with the same filters) for
    the next page: stable while new jobs arrive, and as fast on page 100 as on page 1.
    """
    query = found.where(select(JOBS).order_by(JOBS.c.id.desc()))
    if cursor is not None:
        query = query.where(JOBS.c.id < cursor)
    # Core rows, not ORM objects: a page of 100 jobs and their ~500 events loads in a
    # quarter of the time, and is serialised once (no second validation by FastAPI).
    jobs = session.execute(query.limit(limit + 1).offset(offset)).mappings().all()
    more = len(jobs) > limit
    jobs = jobs[:limit]
    events: dict[int, list[Any]] = {job["id"]: [] for job in jobs}
    if events:
        history = select(EVENTS).where(EVENTS.c.job_id.in_(events)).order_by(EVENTS.c.seq)
        for event in session.execute(history).mappings():
            events[event["job_id"]].append(event)
    page = [
        Job.model_validate(
            {
                **job,
                "events": events[job["id"]],
                "waiting_for": _waiting_for(hub, job),
                **_estimates(hub, job["id"]),
            }
        )
        for job in jobs
    ]
    headers = {"X-Next-Cursor": str(jobs[-1]["id"])} if more else {}
    return Response(JOB_PAGE.dump_json(page), media_type="application/json", headers=headers)


def _waiting_for(hub: HubDep, job: Any) -> str | None:
    """Why a queued job waits: the hub's, not the database's (it is derived, not stored).
    One attribute read of the hub's record from this worker thread: a stale value at worst."""
    if job["status"] != JobStatus.queued:
        return None
    record = hub.jobs.open.get(job["id"])
    return record.waiting_for if record is not None else None


CSV_COLUMNS = (
    "id",
    "status",
    "source",
    "destination",
    "source_floor",
    "destination_floor",
    "priority",
    "robot_id",
    "phase",
    "reason",
    "external_ref",
    "note",
    "created_by",
    "created_at",
    "updated_at",
    "picked_up_at",
    "picked_up_station",
    "delivered_at",
    "delivered_station",
)
CSV_BATCH = 500


@router.get(
    ".csv",
    response_class=StreamingResponse,
    responses={200: {"content": {"text/csv": {"schema": {"type": "string"}}}}},
)
def export_jobs_csv(request: Request, _: CurrentUser, found: JobFilterDep) -> StreamingResponse:
    """The jobs the same filters as `GET /jobs` keep (every page), newest first, as CSV.

    Streamed in batches from the database; a cell that a spreadsheet would run as a
    formula (starting with `=`, `+`, `-`, `@`, tab or CR) is prefixed with `'`.
    """
    sessions = request.app.state.sessions
    stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
    return StreamingResponse(
        _csv_rows(sessions, found),
        media_type="text/csv; charset=utf-8",
        headers={"Content-Disposition": f'attachment; filename="jobs-{stamp}.csv"'},
    )


def _csv_rows(sessions: Any, found: JobFilter) -> Iterator[str]:
    """The CSV text, a batch of rows at a time (a sync generator: Starlette runs it on a
    worker thread, off the event loop)."""
    out = io.StringIO()
    writer = csv.writer(out)
    writer.writerow(CSV_COLUMNS)
    columns = [JOBS.c[name] for name in CSV_COLUMNS]
    last: int | None = None
    while True:
        query = found.where(select(*columns).order_by(JOBS.c.id.desc())).limit(CSV_BATCH)
        if last is not None:
            query = query.where(JOBS.c.id < last)
        with sessions() as session:
            rows = session.execute(query).all()
        for row in rows:
            writer.writerow([safe_cell(value) for value in row])
        yield out.getvalue()
        out.seek(0)
        out.truncate()
        if len(rows) < CSV_BATCH:
            return
        last = rows[-1][0]


FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


def safe_cell(value: object) -> object:
    """A CSV cell a spreadsheet shows as text: text that would start a formula (OWASP's
    CSV injection) gets a leading `'`; times are ISO 8601, None is empty."""
    if value is None:
        return ""
    if isinstance(value, datetime):
        return value.isoformat()
    if isinstance(value, str) and value.startswith(FORMULA_START):
        return "'" + value
    return value


def _estimates(hub: HubDep, job_id: int) -> dict[str, Any]:
    """An open job's live ETAs (the hub's; the database does not keep them)."""
    job = hub.jobs.open.get(job_id)
    if job is None:
        return {}
    return {"eta_pickup": job.eta_pickup, "eta_delivery": job.eta_delivery}


@router.get("/by-ref/{external_ref:path}", response_model=Job, responses=errors(404))
async def get_job_by_ref(
    external_ref: Annotated[Text, Path(max_length=256)],
    request: Request,
    hub: HubDep,
    _: CurrentUser,
) -> Job:
    """The newest job with this `external_ref` (e.g. a LIMS order id), with its history."""
    job_id = await run_in_threadpool(_job_id_by_ref, request, external_ref)
    if job_id is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no job with external_ref {external_ref!r}")
    return await _job(request, hub, job_id)


def _job_id_by_ref(request: Request, external_ref: str) -> int | None:
    with request.app.state.sessions() as session:
        return session.scalar(
            select(JobRow.id)
            .where(JobRow.external_ref == external_ref)
            .order_by(JobRow.id.desc())
            .limit(1)
        )


@router.get("/{job_id}", response_model=Job, responses=errors(404))
async def get_job(job_id: Id, request: Request, hub: HubDep, _: CurrentUser) -> Job:
    return await _job(request, hub, job_id)


@router.get("/{job_id}/route", response_model=JobRoute, responses=errors(404, 409))
async def job_route(job_id: Id, request: Request, hub: HubDep, _: CurrentUser) -> JobRoute:
    """The job's route from source to destination on the current map (drive legs with
    their points, elevator rides), for drawing it on the plan."""
    job = await _job(request, hub, job_id)
    current = hub.map
    if current is None:
        raise HTTPException(status.HTTP_409_CONFLICT, "no map is loaded")
    try:
        route = current.routes().station_route(job.source, job.destination)
    except NoRoute as exc:
        raise HTTPException(
            status.HTTP_409_CONFLICT, f"no route on the current map: {exc}"
        ) from None
    legs = [
        RouteLeg(kind="drive", floor=leg.floor, nodes=leg.nodes, points=leg.points)
        if isinstance(leg, DriveLeg)
        else RouteLeg(
            kind="ride",
            elevator_id=leg.elevator_id,
            from_floor=leg.from_floor,
            to_floor=leg.to_floor,
        )
        for leg in route.legs
    ]
    return JobRoute(
        map_version=current.version, legs=legs, length_m=route.length_m, cost_s=route.cost_s
    )


@router.post("/{job_id}/cancel", response_model=Job, responses=errors(404, 409))
async def cancel_job(job_id: Id, request: Request, hub: HubDep, user: Operator) -> Job:
    """Cancel at once if queued; else the robot stops at a safe point and reports back."""
    try:
        return await hub.call(hub.cancel_job, job_id, user.name)
    except NotFound:
        job = await _job(request, hub, job_id)  # 404 when it never existed
        raise HTTPException(
            status.HTTP_409_CONFLICT, f"job {job_id} already {job.status}"
        ) from None
    except Conflict as exc:
        raise HTTPException(status.HTTP_409_CONFLICT, str(exc)) from None
