"""Elevator leases: who holds each car and who waits for it (paper 3.4)."""

from fastapi import APIRouter

from backend.api.deps import CurrentUser, HubDep
from backend.schemas.admin import Elevator

router = APIRouter(prefix="/elevators", tags=["elevators"])


@router.get("", response_model=list[Elevator])
def list_elevators(hub: HubDep, _: CurrentUser) -> list[Elevator]:
    return hub.elevator_views()
