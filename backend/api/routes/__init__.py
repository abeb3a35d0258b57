"""One router module per resource; `api_router` collects them under /api/v1."""

from fastapi import APIRouter

from backend.api.routes import (
    alerts,
    api_keys,
    auth,
    elevators,
    events,
    health,
    jobs,
    map_elements,
    map_survey,
    maps,
    robot_socket,
    robots,
    stations,
    users,
)

api_router = APIRouter(prefix="/api/v1")
ROUTERS = [
    module.router
    for module in (
        health,
        auth,
        robot_socket,
        robots,
        stations,
        maps,
        map_survey,
        map_elements,
        jobs,
        elevators,
        alerts,
        users,
        api_keys,
        events,
    )
]
for router in ROUTERS:
    api_router.include_router(router)
