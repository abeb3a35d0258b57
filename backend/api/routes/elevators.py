"""Elevator leases: who holds each car, who waits for it, who is inside (paper 3.4)."""

from fastapi import APIRouter, HTTPException, status

from backend.api.deps import Admin, CurrentUser, HubDep
from backend.api.responses import errors
from backend.fleet.hub import Conflict, NotFound
from backend.schemas.admin import Elevator, ElevatorOutOfService

router = APIRouter(prefix="/elevators", tags=["elevators"])


@router.get("", response_model=list[Elevator])
async def list_elevators(hub: HubDep, _: CurrentUser) -> list[Elevator]:
    return hub.elevator_views()


@router.post("/{elevator_id}/release", response_model=Elevator, responses=errors(404, 409))
async def release_lease(elevator_id: str, hub: HubDep, admin: Admin) -> Elevator:
    """End the lease of a car whose holder cannot (its robot is dead or was carried out).

    Only for when the car is known to be empty: the next waiting robot is granted it. The
    release is recorded as an alert naming who did it.
    """
    try:
        return await hub.call(hub.release_lease, elevator_id, admin.name)
    except NotFound:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no elevator {elevator_id!r}") from None
    except Conflict as exc:
        raise HTTPException(status.HTTP_409_CONFLICT, str(exc)) from None


async def _set_service(hub: HubDep, elevator_id: str, reason: str | None, by: str) -> Elevator:
    try:
        return await hub.call(hub.set_elevator_service, elevator_id, reason, by)
    except NotFound:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no elevator {elevator_id!r}") from None


@router.post("/{elevator_id}/out-of-service", response_model=Elevator, responses=errors(404))
async def take_elevator_out_of_service(
    elevator_id: str, body: ElevatorOutOfService, hub: HubDep, admin: Admin
) -> Elevator:
    """Jobs whose route rides this car wait in the queue, saying why; dispatch passes them
    over and no robot is granted the car (one inside keeps its lease until it is out).
    Kept across restarts."""
    return await _set_service(hub, elevator_id, body.reason, admin.name)


@router.post("/{elevator_id}/in-service", response_model=Elevator, responses=errors(404))
async def put_elevator_back_in_service(elevator_id: str, hub: HubDep, admin: Admin) -> Elevator:
    """The car is granted again and the jobs waiting for it are dispatched."""
    return await _set_service(hub, elevator_id, None, admin.name)
