"""Liveness: no credential needed. A standby server answers 503 (backend/failover.py)."""

from importlib.metadata import PackageNotFoundError, version

from fastapi import APIRouter, Request, Response

from backend.failover import STANDBY_DETAIL
from backend.fleet.hub import FleetHub

router = APIRouter(prefix="/health", tags=["health"])

try:
    VERSION = version("labfleet")
except PackageNotFoundError:  # pragma: no cover
    VERSION = "0"


@router.get(
    "",
    responses={
        503: {
            "description": "A standby server (failover on PostgreSQL): `status` is `standby`; "
            "the active server is another one"
        }
    },
)
async def health(request: Request, response: Response) -> dict[str, object]:
    """Answered on the event loop without the database: if this is slow, the loop is."""
    if not request.app.state.leadership.active:
        response.status_code = 503
        response.headers["Retry-After"] = "1"
        return {"status": "standby", "version": VERSION, "detail": STANDBY_DETAIL}
    hub: FleetHub = request.app.state.hub
    gateways = request.app.state.robot_gateways
    return {
        "status": "ok",
        "version": VERSION,
        "map_version": hub.map.version if hub.map else None,
        **hub.health(),
        # robots served by gateway processes (backend.gateway); null: none run
        "robot_gateway_sessions": gateways.sessions() if gateways is not None else None,
    }
