"""The fleet table (paper Table 3) and robot registration."""

from typing import Annotated

from fastapi import APIRouter, HTTPException, Query, status
from sqlalchemy import select

from backend.api.deps import Admin, CurrentUser, HubDep, SessionDep, SettingsDep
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


@router.post(
    "", response_model=RobotWithToken, status_code=status.HTTP_201_CREATED, responses=errors(409)
)
async def create_robot(
    body: RobotCreate, hub: HubDep, settings: SettingsDep, _: Admin
) -> RobotWithToken:
    """Register a robot (or rotate its token); the token is shown once. With `vda5050` the
    robot is a VDA 5050 vehicle (docs/vda5050.md): the token is unused, the server's VDA 5050
    master control drives it over MQTT."""
    identity = None
    if body.vda5050 is not None:
        identity = body.vda5050.model_dump()
        identity["interface_name"] = identity["interface_name"] or settings.vda5050_interface
        for other in hub.robots.live.values():
            if (
                other.id != body.id
                and other.vda5050 is not None
                and all(
                    other.vda5050.get(k) == identity[k]
                    for k in ("manufacturer", "serial_number", "interface_name")
                )
            ):
                raise HTTPException(
                    status.HTTP_409_CONFLICT,
                    f"robot {other.id!r} is already VDA 5050 vehicle "
                    f"{identity['manufacturer']}/{identity['serial_number']}",
                )
    robot, token = await hub.call(hub.create_robot, body.id, body.name, body.charger, identity)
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
