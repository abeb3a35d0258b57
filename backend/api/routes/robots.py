"""The fleet table (paper Table 3) and robot registration."""

from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Query, status
from sqlalchemy import select

from backend.api.deps import Admin, CurrentUser, HubDep, Operator, SessionDep, SettingsDep, Settled
from backend.api.responses import errors
from backend.db.models import JobEventRow
from backend.fleet.hub import Conflict, NotFound
from backend.schemas.job import JobEvent
from backend.schemas.robot import (
    OutOfServiceBody,
    Robot,
    RobotCommandBody,
    RobotCreate,
    RobotWithToken,
)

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
    _settled: Settled,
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


# ---------------------------------------------------------------- operators' commands


async def _command(hub: HubDep, robot_id: str, fn: Any, *args: Any) -> Robot:
    try:
        return await hub.call(fn, robot_id, *args)
    except NotFound:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no robot {robot_id!r}") from None
    except Conflict as exc:
        raise HTTPException(status.HTTP_409_CONFLICT, str(exc)) from None


@router.post("/{robot_id}/pause", response_model=Robot, responses=errors(404))
async def pause_robot(
    robot_id: str, hub: HubDep, user: Operator, body: RobotCommandBody | None = None
) -> Robot:
    """Stop the robot after the step it is in (at most a metre, or a turn) and hold it
    there, with or without a job; a job goes on after `resume`. Dispatch skips it."""
    reason = body.reason if body else ""
    return await _command(hub, robot_id, hub.command_robot, "pause", reason, user.name)


@router.post("/{robot_id}/resume", response_model=Robot, responses=errors(404))
async def resume_robot(robot_id: str, hub: HubDep, user: Operator) -> Robot:
    """Let a paused robot move again: its job goes on where it stopped."""
    return await _command(hub, robot_id, hub.command_robot, "resume", "", user.name)


@router.post("/{robot_id}/go-charge", response_model=Robot, responses=errors(404, 409))
async def send_robot_to_charger(robot_id: str, hub: HubDep, user: Operator) -> Robot:
    """Send an idle robot to its home charger to dock (409 while it has a job or is paused
    or away)."""
    return await _command(hub, robot_id, hub.command_robot, "go_charge", "", user.name)


@router.post("/{robot_id}/out-of-service", response_model=Robot, responses=errors(404))
async def take_robot_out_of_service(
    robot_id: str, body: OutOfServiceBody, hub: HubDep, user: Operator
) -> Robot:
    """Dispatch gives the robot no more jobs (one it has runs to its end); the reason is
    shown on it until it is back in service. Kept across restarts."""
    return await _command(hub, robot_id, hub.set_robot_service, body.reason, user.name)


@router.post("/{robot_id}/in-service", response_model=Robot, responses=errors(404))
async def put_robot_back_in_service(robot_id: str, hub: HubDep, user: Operator) -> Robot:
    """The robot takes jobs again."""
    return await _command(hub, robot_id, hub.set_robot_service, None, user.name)
