"""What the events stream (`/api/v1/events`) carries: one typed model per event.

The first frame a subscriber gets is a `Snapshot`; then `EventBatch` frames, each holding
the newest state of every entity that changed since the last frame (a robot, a job, an
alert, an elevator, the map version). A `Snapshot` may come again at any time (after the
subscriber fell far behind); it replaces what the subscriber knew. The OpenAPI documents
these models (`GET /api/v1/events` answers with the snapshot), and the web app's types are
generated from it.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

from backend.schemas.admin import Alert, Elevator
from backend.schemas.job import JobSummary
from backend.schemas.robot import Robot


class Event(BaseModel):
    # Fields with defaults are always sent, so the schema says they are there.
    model_config = ConfigDict(json_schema_serialization_defaults_required=True)


class RobotChanged(Event):
    type: Literal["robot"] = "robot"
    robot: Robot


class JobChanged(Event):
    type: Literal["job"] = "job"
    job: JobSummary


class AlertChanged(Event):
    type: Literal["alert"] = "alert"
    alert: Alert


class ElevatorChanged(Event):
    type: Literal["elevator"] = "elevator"
    elevator: Elevator


class MapChanged(Event):
    type: Literal["map"] = "map"
    version: int


FleetEvent = Annotated[
    RobotChanged | JobChanged | AlertChanged | ElevatorChanged | MapChanged,
    Field(discriminator="type"),
]


class EventBatch(Event):
    """Changes since the previous frame, the newest state of each entity once."""

    type: Literal["events"] = "events"
    events: list[FleetEvent]


class Snapshot(Event):
    """The whole current picture: what a subscriber gets first."""

    type: Literal["snapshot"] = "snapshot"
    robots: list[Robot]
    jobs: list[JobSummary] = Field(
        description="jobs on robots, the first 100 waiting, and the 50 that ended last"
    )
    queued_total: int = Field(description="jobs waiting in all (GET /jobs lists every one)")
    alerts: list[Alert] = Field(description="unacknowledged alerts")
    elevators: list[Elevator]
    map_version: int | None


EventFrame = Annotated[Snapshot | EventBatch, Field(discriminator="type")]
