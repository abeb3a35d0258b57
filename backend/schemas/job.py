"""Transport jobs and their event history."""

from __future__ import annotations

from datetime import datetime
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from backend.schemas import Text
from backend.states import JobStatus
from maps.model import Int

# The priority of a job that names none, over REST as in the web app's form.
DEFAULT_PRIORITY = 5


class JobCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    source: str = Field(min_length=1, description="station id where the robot grasps")
    destination: str = Field(min_length=1, description="station id where the robot places")
    priority: Int = Field(
        DEFAULT_PRIORITY, ge=0, le=10, description="higher runs first; the web app's default too"
    )
    external_ref: Text | None = Field(None, max_length=256, description="e.g. a LIMS order id")
    note: Text = Field("", max_length=2000)


class JobEvent(BaseModel):
    model_config = ConfigDict(
        from_attributes=True, json_schema_serialization_defaults_required=True
    )

    seq: int
    kind: str
    phase: str | None = None
    reason: str | None = None
    detail: str = ""
    robot_id: str | None = None
    ts: datetime


class JobSummary(BaseModel):
    """A job without its history: what the events stream carries (its newest entry is
    `last_event`; GET /jobs/{id} has the whole history)."""

    model_config = ConfigDict(
        from_attributes=True, json_schema_serialization_defaults_required=True
    )

    id: int
    source: str
    destination: str
    source_floor: int | None = None
    destination_floor: int | None = None
    floors: list[int] = Field(default_factory=list)
    priority: int = 0
    external_ref: str | None = None
    note: str = ""
    status: JobStatus
    robot_id: str | None = None
    phase: str | None = None
    map_version: int | None = None
    reason: str | None = None
    cancel_requested: bool = False
    created_at: datetime
    updated_at: datetime
    created_by: str = ""
    picked_up_at: datetime | None = Field(
        None, description="when the robot had the plate from `picked_up_station` on board"
    )
    picked_up_station: str | None = None
    delivered_at: datetime | None = Field(
        None,
        description="when the plate was placed at `delivered_station` (the job is "
        "`completed` later, once the robot is back on its charger)",
    )
    delivered_station: str | None = None
    waiting_for: str | None = Field(
        None, description="why a queued job waits (e.g. an elevator on its route is out of service)"
    )
    eta_pickup: datetime | None = Field(
        None,
        description="estimated pick-up time of a queued or running job (docs/lims.md: ETA); "
        "null once picked up, when it ended, or when no robot can take it",
    )
    eta_delivery: datetime | None = Field(
        None, description="estimated delivery time; null once delivered or ended, or unknown"
    )
    last_event: JobEvent | None = None


class Job(JobSummary):
    """A job with its whole history."""

    events: list[JobEvent] = Field(default_factory=list)


class RouteLeg(BaseModel):
    """One leg of a route: a drive on one floor (its nodes, and their points in the
    building frame, metres) or an elevator ride between two floors."""

    kind: Literal["drive", "ride"]
    floor: int | None = None
    nodes: list[str] = Field(default_factory=list)
    points: list[tuple[float, float]] = Field(default_factory=list)
    elevator_id: str | None = None
    from_floor: int | None = None
    to_floor: int | None = None


class JobRoute(BaseModel):
    """The backbone route (3.3.2) from a job's source to its destination on the current map."""

    map_version: int
    legs: list[RouteLeg]
    length_m: float
    cost_s: float = Field(description="estimated seconds, rides and waits included")
