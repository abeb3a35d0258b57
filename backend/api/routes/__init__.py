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
    vda5050,
    webhooks,
)

api_router = APIRouter(prefix="/api/v1")
# Requests are matched against routers in this order: the busiest come first.
ROUTERS = [
    module.router
    for module in (
        jobs,
        robot_socket,
        events,
        health,
        robots,
        auth,
        elevators,
        alerts,
        stations,
        maps,
        map_survey,
        map_elements,
        users,
        api_keys,
        webhooks,
        vda5050,
    )
]
for router in ROUTERS:
    api_router.include_router(router)
