"""The VDA 5050 master control (docs/vda5050.md): its counts, and pausing a vehicle."""

from fastapi import APIRouter, HTTPException, Request, status

from backend.api.deps import CurrentUser, Operator
from backend.api.responses import errors
from backend.schemas.vda5050 import PauseRequest, Vda5050Status
from backend.vda5050.bridge import Vda5050Bridge

router = APIRouter(prefix="/vda5050", tags=["vda5050"])


def _bridge(request: Request) -> Vda5050Bridge | None:
    return getattr(request.app.state, "vda5050", None)


@router.get("", response_model=Vda5050Status)
async def vda5050_status(request: Request, _: CurrentUser) -> Vda5050Status:
    """The broker connection, messages received, accepted, published and ignored (by
    reason), unknown vehicles heard, and each vehicle's session."""
    bridge = _bridge(request)
    return bridge.status() if bridge is not None else Vda5050Status(enabled=False)


@router.post("/vehicles/{robot_id}/pause", response_model=Vda5050Status, responses=errors(404, 409))
async def pause_vehicle(
    robot_id: str, body: PauseRequest, request: Request, _: Operator
) -> Vda5050Status:
    """Pause (`startPause`) or resume (`stopPause`) a VDA 5050 vehicle where it is."""
    bridge = _bridge(request)
    if bridge is None:
        raise HTTPException(status.HTTP_409_CONFLICT, "the VDA 5050 master control is off")
    session = bridge.session_of(robot_id)
    if session is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no VDA 5050 vehicle {robot_id!r} heard")
    await session.pause(body.paused)
    return bridge.status()
