"""Transport jobs: submit (idempotent), list, read with history, cancel."""

from typing import Annotated

from fastapi import APIRouter, Header, HTTPException, Query, Response, status
from sqlalchemy import select
from sqlalchemy.orm import selectinload

from backend.api.deps import CurrentUser, HubDep, Operator, SessionDep
from backend.db.models import JobRow
from backend.fleet.hub import Conflict, JobRejected, NotFound
from backend.schemas import Text
from backend.schemas.job import Job, JobCreate
from backend.states import JobStatus

router = APIRouter(prefix="/jobs", tags=["jobs"])


@router.post("", response_model=Job, status_code=status.HTTP_201_CREATED)
async def create_job(
    body: JobCreate,
    hub: HubDep,
    user: Operator,
    response: Response,
    idempotency_key: Annotated[Text | None, Header(max_length=256)] = None,
) -> Job:
    """Queue a job; the same `Idempotency-Key` returns the same job (200), never a second."""
    try:
        job, created = await hub.call(hub.create_job, body, user.name, idempotency_key)
    except JobRejected as exc:
        raise HTTPException(
            422,
            [{"loc": ["body", exc.field], "msg": exc.message, "type": "value_error"}],
        ) from None
    if not created:
        response.status_code = status.HTTP_200_OK
    return job


@router.get("", response_model=list[Job])
def list_jobs(
    session: SessionDep,
    _: CurrentUser,
    status_filter: Annotated[
        str | None, Query(alias="status", description="comma-separated, e.g. queued,running")
    ] = None,
    robot_id: str | None = None,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    offset: Annotated[int, Query(ge=0)] = 0,
) -> list[Job]:
    query = select(JobRow).options(selectinload(JobRow.events)).order_by(JobRow.id.desc())
    if status_filter:
        wanted = [s.strip() for s in status_filter.split(",") if s.strip()]
        unknown = [s for s in wanted if s not in JobStatus.__members__]
        if unknown:
            raise HTTPException(
                422,
                [
                    {
                        "loc": ["query", "status"],
                        "msg": f"unknown status {unknown[0]!r}",
                        "type": "value_error",
                    }
                ],
            )
        query = query.where(JobRow.status.in_(wanted))
    if robot_id:
        query = query.where(JobRow.robot_id == robot_id)
    rows = session.scalars(query.limit(limit).offset(offset)).all()
    return [Job.model_validate(r) for r in rows]


@router.get("/{job_id}", response_model=Job)
def get_job(job_id: int, session: SessionDep, _: CurrentUser) -> Job:
    row = session.get(JobRow, job_id, options=[selectinload(JobRow.events)])
    if row is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no job {job_id}")
    return Job.model_validate(row)


@router.post("/{job_id}/cancel", response_model=Job)
async def cancel_job(job_id: int, hub: HubDep, user: Operator) -> Job:
    """Cancel at once if queued; else the robot stops at a safe point and reports back."""
    try:
        return await hub.call(hub.cancel_job, job_id, user.name)
    except NotFound:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no job {job_id}") from None
    except Conflict as exc:
        raise HTTPException(status.HTTP_409_CONFLICT, str(exc)) from None
