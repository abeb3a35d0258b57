"""Liveness: no credential needed."""

from importlib.metadata import PackageNotFoundError, version

from fastapi import APIRouter

from backend.api.deps import HubDep

router = APIRouter(prefix="/health", tags=["health"])

try:
    VERSION = version("labfleet")
except PackageNotFoundError:  # pragma: no cover
    VERSION = "0"


@router.get("")
async def health(hub: HubDep) -> dict[str, object]:
    """Answered on the event loop without the database: if this is slow, the loop is."""
    return {
        "status": "ok",
        "version": VERSION,
        "map_version": hub.map.version if hub.map else None,
        **hub.health(),
    }
