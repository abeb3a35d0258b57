"""Elevator leases: who holds each car, who waits for it, who is inside (paper 3.4)."""

from fastapi import APIRouter, HTTPException, status

from backend.api.deps import Admin, CurrentUser, HubDep
from backend.api.responses import errors
from backend.fleet.hub import Conflict, NotFound
from backend.schemas.admin import Elevator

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
