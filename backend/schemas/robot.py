"""Robot as the API shows it (paper Table 3 plus batteries, floor, pose, job, lease)."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, Field

from backend.schemas import Text
from robot_agent.protocol import Battery, Pose


class Robot(BaseModel):
    id: str
    name: str = ""
    ip: str | None = None
    connected: bool = False
    status: str = "unknown"
    batteries: list[Battery] = Field(default_factory=list)
    floor: int | None = None
    pose: Pose | None = None
    current_job: int | None = None
    phase: str | None = None
    map_version: int | None = None
    elevator_lease: str | None = None
    last_seen: datetime | None = None
    charger: str | None = None


class RobotCreate(BaseModel):
    id: str = Field(min_length=1, max_length=32, pattern=r"^[A-Za-z0-9_-]+$", examples=["1A"])
    name: Text = Field("", max_length=128)
    charger: Text | None = Field(
        None, max_length=64, description="station id of the robot's home charger"
    )


class RobotWithToken(BaseModel):
    robot: Robot
    token: str = Field(description="shown once; the robot agent connects with it")
