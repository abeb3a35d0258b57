"""The fleet table (paper Table 3) and robot registration."""

from typing import Annotated

from fastapi import APIRouter, HTTPException, Query, status
from sqlalchemy import select

from backend.api.deps import Admin, CurrentUser, HubDep, SessionDep
from backend.api.responses import errors
from backend.db.models import JobEventRow
from backend.fleet.hub import NotFound
from backend.schemas.job import JobEvent
from backend.schemas.robot import Robot, RobotCreate, RobotWithToken

router = APIRouter(prefix="/robots", tags=["robots"])


# The fleet's state lives on the event loop: these read it there (async), never in a thread.
@router.get("", response_model=list[Robot])
async def list_robots(hub: HubDep, _: CurrentUser) -> list[Robot]:
    return hub.robot_views()


@router.get("/{robot_id}", response_model=Robot, responses=errors(404))
async def get_robot(robot_id: str, hub: HubDep, _: CurrentUser) -> Robot:
    try:
        return hub.robot_view(robot_id)
    except NotFound:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no robot {robot_id!r}") from None


@router.post("", response_model=RobotWithToken, status_code=status.HTTP_201_CREATED)
async def create_robot(body: RobotCreate, hub: HubDep, _: Admin) -> RobotWithToken:
    """Register a robot (or rotate its token); the token is shown once."""
    robot, token = await hub.call(hub.create_robot, body.id, body.name, body.charger)
    return RobotWithToken(robot=robot, token=token)


@router.get("/{robot_id}/events", response_model=list[JobEvent], responses=errors(404))
def robot_events(
    robot_id: str,
    session: SessionDep,
    hub: HubDep,
    _: CurrentUser,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
) -> list[JobEvent]:
    if robot_id not in hub.robots.live:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no robot {robot_id!r}")
    rows = session.scalars(
        select(JobEventRow)
        .where(JobEventRow.robot_id == robot_id)
        .order_by(JobEventRow.ts.desc(), JobEventRow.id.desc())
        .limit(limit)
    ).all()
    return [JobEvent.model_validate(r) for r in rows]
