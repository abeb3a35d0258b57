"""Robot as the API shows it (paper Table 3 plus batteries, floor, pose, job, lease)."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from backend.schemas import Text
from backend.states import RobotStatus
from robot_agent.protocol import Battery, Payload, Pose, StarGazerLink

RobotKind = Literal["labfleet", "vda5050"]
# VDA 5050 topic levels: no MQTT wildcards or separators (topics are
# <interface>/v2/<manufacturer>/<serial>/<topic>).
TopicLevel = Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9._-]+$")]


class Vda5050Identity(BaseModel):
    """Who a VDA 5050 vehicle is on MQTT (its topics' manufacturer and serial number)."""

    model_config = ConfigDict(extra="forbid")

    manufacturer: TopicLevel
    serial_number: TopicLevel
    interface_name: TopicLevel | None = Field(
        None,
        description="the topics' first level; default: the server's LABFLEET_VDA5050_INTERFACE",
    )


class Robot(BaseModel):
    # Every field is always sent: the schema (and the web app's types) say so.
    model_config = ConfigDict(json_schema_serialization_defaults_required=True)

    id: str
    name: str = ""
    ip: str | None = None
    connected: bool = False
    status: RobotStatus = RobotStatus.unknown
    batteries: list[Battery] = Field(default_factory=list)
    floor: int | None = None
    pose: Pose | None = None
    current_job: int | None = None
    phase: str | None = None
    map_version: int | None = None
    elevator_lease: str | None = None
    last_seen: datetime | None = None
    charger: str | None = None
    payload: Payload | None = Field(None, description="the plate on board, if any")
    elevator: str | None = Field(None, description="the car the robot stands in, if any")
    stargazer: StarGazerLink | None = Field(
        None,
        description="the link to the StarGazer on the robot's serial port, as the robot last "
        "reported it; null when the robot reads the sensor through its RMC",
    )
    paused: bool = Field(False, description="an operator paused it: it stands after its step")
    out_of_service: bool = Field(False, description="dispatch gives it no jobs")
    service_reason: str | None = Field(None, description="why it is out of service")
    service_by: str | None = None
    service_since: datetime | None = None

    kind: RobotKind = Field(
        "labfleet", description="labfleet: runs the LabFleet agent; vda5050: a VDA 5050 vehicle"
    )
    vda5050: Vda5050Identity | None = Field(None, description="a VDA 5050 vehicle's identity")
    factsheet: dict[str, Any] | None = Field(
        None, description="a VDA 5050 vehicle's last factsheet, as it sent it"
    )


class RobotCommandBody(BaseModel):
    model_config = ConfigDict(extra="forbid")

    reason: Text = Field("", max_length=256, description="shown on the robot and its job")


class OutOfServiceBody(BaseModel):
    model_config = ConfigDict(extra="forbid")

    reason: Text = Field(
        min_length=1, max_length=256, description="shown on the robot, e.g. 'gripper repair'"
    )


class RobotCreate(BaseModel):
    id: str = Field(min_length=1, max_length=32, pattern=r"^[A-Za-z0-9_-]+$", examples=["1A"])
    name: Text = Field("", max_length=128)
    charger: Text | None = Field(
        None, max_length=64, description="station id of the robot's home charger"
    )
    vda5050: Vda5050Identity | None = Field(
        None, description="register a VDA 5050 vehicle (kind vda5050) instead of an agent"
    )


class RobotWithToken(BaseModel):
    robot: Robot
    token: str = Field(description="shown once; the robot agent connects with it")
