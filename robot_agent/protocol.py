"""The wire contract between the RRC (backend) and a robot's MFS (robot_agent).

JSON messages over one websocket per robot. Every message has `type`, a per-sender
increasing `seq` and a timestamp `ts` (seconds since the epoch). Parse incoming text with
`parse_to_agent` / `parse_to_server`; both raise `ProtocolError` naming the problem.

Soft state (`state`): the newest wins, old ones may be dropped, never acknowledged.
Hard state (`assign_job`, `job_event`): written to the database before it is acknowledged
with `ack`, retransmitted after a reconnect until acknowledged, idempotent by job id and
event seq. Field names follow VDA 5050 where it fits (order ids, state of charge, map ids).

This module must stay free of heavy imports: the server imports it, and the agent runs on
robots without the server's dependencies.
"""

from __future__ import annotations

import json
import time
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError

PROTOCOL_VERSION = 1
MAX_MESSAGE_BYTES = 1_000_000  # a whole map fits; anything larger is refused

# Ids and counters fit a database's signed 64-bit integer; larger ones are refused.
Id = Annotated[int, Field(ge=0, lt=2**63)]

RobotStatus = Literal["unknown", "idle", "executing", "charging", "error"]
# A StarGazer on the robot's serial port: `connected` (lines arrive), `silent` (the port is
# open but sends nothing: the sensor is unpowered or its cable is loose), `disconnected`
# (the port is gone, e.g. the USB adapter was unplugged; the agent reopens it).
StarGazerLink = Literal["connected", "silent", "disconnected"]
# ITMS phases (paper 3.3.2 a-f); elevator phases happen inside the legs that need them.
Phase = Literal[
    "to_source",
    "grasping",
    "to_destination",
    "placing",
    "to_charger",
    "docking",
    "elevator_entry",
    "elevator_ride",
    "charging",
]
JobEventKind = Literal[
    "accepted",  # the robot took the job (robot busy)
    "started",  # transportation started
    "phase",  # a new phase began
    "problem",  # something went wrong; the job stops, the robot returns to its charger
    "finished",  # placed; transportation finished (robot may still be driving home)
    "failed",  # the job ended without success (reason in `reason`)
    "cancelled",  # the job was cancelled at a safe point
    "returned",  # after the job ended: its plate was put down again (`return_payload`)
    "landmark_unknown",  # a landmark was read that the job's map does not have (`landmark`)
]
ProblemReason = Literal[
    "wrong_points",
    "arm_failure",
    "elevator_failure",
    "door_failure",  # an automatic door on the route stayed shut
    "docking_failure",  # no charging current after docking on the charger
    "battery_low",
    "cancelled",
    "lost",
    "vehicle_error",  # a VDA 5050 vehicle reported a FATAL error (backend/vda5050)
]


class Message(BaseModel):
    # NaN and infinity are not numbers a robot can be at (and JSON cannot carry them).
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    seq: Id
    ts: float = Field(default_factory=time.time)


# ---------------------------------------------------------------- shared parts


class Pose(BaseModel):
    """A pose in the building frame (eqs. 6-7); `inferred` when no landmark was read."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    x: float
    y: float
    theta: float  # degrees, (-180, 180]
    floor: int
    landmark: int | None = None
    inferred: bool = False
    # A StarGazer ID read here that the job's map does not have: the fix was inferred from
    # the last and next landmarks of the route, or dead-reckoned from the last fix (3.2).
    unknown_landmark: int | None = None


class Payload(BaseModel):
    """A plate on the robot (cargo is state): grasped for `job_id` at `station`.

    An agent that restarted knows only that its gripper holds something (both None); the
    RRC remembers which job and station it came from.
    """

    model_config = ConfigDict(extra="forbid")

    job_id: Id | None = None
    station: str | None = None


class Battery(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str  # "main" (drive) or "aux" (arm, computer); the H20 has two
    percent: float = Field(ge=0, le=100)
    charging: bool = False


# ---------------------------------------------------------------- agent -> server


class Hello(Message):
    """First message after connecting. `active_jobs` lets the server reconcile."""

    type: Literal["hello"] = "hello"
    robot_id: str
    protocol: int = PROTOCOL_VERSION
    agent_version: str = ""
    map_version: int | None = None
    active_jobs: list[Id] = Field(default_factory=list, max_length=100)
    payload: Payload | None = None  # what the robot carries now
    elevator: str | None = None  # the car the robot is inside now (it must leave it first)
    leases: list[str] = Field(default_factory=list)  # cars whose lease this agent holds


class State(Message):
    """Soft state, sent at a steady rate."""

    type: Literal["state"] = "state"
    status: RobotStatus
    pose: Pose | None = None
    batteries: list[Battery] = Field(default_factory=list)
    job_id: Id | None = None
    phase: Phase | None = None
    map_version: int | None = None
    charger: str | None = None  # station id of the robot's home charger
    payload: Payload | None = None  # the plate on board, if any
    elevator: str | None = None  # the car the robot is inside, if any
    # The serial StarGazer's link; None when its lines come through the RMC.
    stargazer: StarGazerLink | None = None


class JobEvent(Message):
    """Hard state: one event of a job. `event_seq` increases per job from 1."""

    type: Literal["job_event"] = "job_event"
    job_id: Id
    event_seq: Annotated[int, Field(ge=1, lt=2**63)]
    kind: JobEventKind
    phase: Phase | None = None
    reason: ProblemReason | None = None
    detail: str = ""
    map_version: int | None = None
    landmark: int | None = None  # the StarGazer ID of a `landmark_unknown` event


class MapAck(Message):
    """The robot loaded map version `map_version`."""

    type: Literal["map_ack"] = "map_ack"
    map_version: int


class LeaseRequest(Message):
    """Ask for the elevator before driving into it (paper 3.4: one robot per car)."""

    type: Literal["lease_request"] = "lease_request"
    elevator_id: str
    job_id: Id | None = None
    from_floor: int
    to_floor: int


class LeaseRelease(Message):
    """The robot is out of the car: its lease (or its place in the queue) ends."""

    type: Literal["lease_release"] = "lease_release"
    elevator_id: str


class SurveyPair(BaseModel):
    """One offset read between two landmarks of `floor` (floor axes, metres; maps.refine)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    floor: int
    from_id: Annotated[int, Field(ge=0, le=65535)]
    to_id: Annotated[int, Field(ge=0, le=65535)]
    dx: Annotated[float, Field(ge=-100, le=100)]
    dy: Annotated[float, Field(ge=-100, le=100)]


class SurveyReadings(Message):
    """Soft: offsets the robot read between landmarks while it drove (robot-assisted survey,
    issue 21), on map version `map_version`; the RRC aggregates them per landmark pair."""

    type: Literal["survey_readings"] = "survey_readings"
    map_version: int
    readings: list[SurveyPair] = Field(max_length=1000)


class Ack(Message):
    """Acknowledges the peer's hard message with sequence number `ack_seq`."""

    type: Literal["ack"] = "ack"
    ack_seq: Id


class ErrorReply(Message):
    """A message was refused; `code` is machine-readable, `message` names the problem."""

    type: Literal["error"] = "error"
    code: str
    message: str
    ref_seq: Id | None = None


ToServer = Annotated[
    Hello
    | State
    | JobEvent
    | MapAck
    | LeaseRequest
    | LeaseRelease
    | SurveyReadings
    | Ack
    | ErrorReply,
    Field(discriminator="type"),
]

# ---------------------------------------------------------------- server -> agent


class Welcome(Message):
    type: Literal["welcome"] = "welcome"
    robot_id: str
    protocol: int = PROTOCOL_VERSION


class MapUpdate(Message):
    """The current map; the robot answers with `map_ack` once it has loaded it."""

    type: Literal["map"] = "map"
    map_version: int
    building: dict[str, Any]


class AssignJob(Message):
    """Hard state: run this transport job (charger -> source -> destination -> charger)."""

    type: Literal["assign_job"] = "assign_job"
    job_id: Id
    order_id: str  # VDA 5050 orderId
    source: str  # station id (grasp)
    destination: str  # station id (place)
    map_version: int
    priority: int = 0


class CancelJob(Message):
    type: Literal["cancel_job"] = "cancel_job"
    job_id: Id
    reason: str = ""


class ReturnPayload(Message):
    """Hard state: put the plate of ended job `job_id` down at `station`, then go home.

    Sent to a robot that still carries a plate after its job failed or was lost; the robot
    takes no new work until its state reports no payload. Its events for this job (phases,
    then `returned` or `problem`) are numbered from `event_seq_from`.
    """

    type: Literal["return_payload"] = "return_payload"
    job_id: Id
    station: str
    event_seq_from: Annotated[int, Field(ge=1, lt=2**63)]
    reason: str = ""


class RobotCommand(Message):
    """Hard state: an operator's command to the robot (acknowledged with `ack`).

    `pause` stops motion after the current step (at most `max_step_m`, or a turn) and holds
    the robot there, job or not; `resume` goes on where it stopped; `go_charge` sends an
    idle robot to its home charger and docks it. An agent that does not know this message
    logs it and goes on (the RRC sends it again after a reconnect while it still applies).
    """

    type: Literal["robot_command"] = "robot_command"
    command: Literal["pause", "resume", "go_charge"]
    reason: str = Field("", max_length=256)


class LeaseGranted(Message):
    type: Literal["lease_granted"] = "lease_granted"
    elevator_id: str
    job_id: Id | None = None


class LeaseQueued(Message):
    type: Literal["lease_queued"] = "lease_queued"
    elevator_id: str
    position: int  # 1 = next


ToAgent = Annotated[
    Welcome
    | MapUpdate
    | AssignJob
    | CancelJob
    | ReturnPayload
    | RobotCommand
    | LeaseGranted
    | LeaseQueued
    | Ack
    | ErrorReply,
    Field(discriminator="type"),
]

HARD_TO_SERVER = (JobEvent,)
HARD_TO_AGENT = (AssignJob, CancelJob, ReturnPayload, RobotCommand)


class ProtocolError(ValueError):
    """An incoming message could not be used; `code` says why in one word."""

    def __init__(self, code: str, message: str, ref_seq: int | None = None) -> None:
        super().__init__(message)
        self.code = code
        self.message = message
        self.ref_seq = ref_seq


_to_server: TypeAdapter[ToServer] = TypeAdapter(ToServer)
_to_agent: TypeAdapter[ToAgent] = TypeAdapter(ToAgent)


def _parse(adapter: TypeAdapter[Any], raw: str | bytes) -> Any:
    if len(raw) > MAX_MESSAGE_BYTES:
        raise ProtocolError("too_large", f"message of {len(raw)} bytes exceeds {MAX_MESSAGE_BYTES}")
    try:
        # pydantic's own JSON parser: half the CPU of json.loads + validate_python, which
        # counts at thousands of states a second. A message it refuses takes the slow
        # path below, which says what is wrong with it.
        return adapter.validate_json(raw)
    except ValidationError:
        pass
    try:
        data = json.loads(raw)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ProtocolError("bad_json", f"not JSON: {exc}") from None
    except RecursionError:
        raise ProtocolError("bad_json", "not JSON: nested too deeply") from None
    if not isinstance(data, dict):
        raise ProtocolError("bad_message", "a message must be a JSON object")
    seq = data.get("seq") if isinstance(data.get("seq"), int) else None
    try:
        return adapter.validate_python(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "message"
        raise ProtocolError("invalid", f"{where}: {first['msg']}", seq) from None


def parse_to_server(raw: str | bytes) -> ToServer:
    """Parse a message a robot sent; raises ProtocolError naming the field at fault."""
    return _parse(_to_server, raw)


def parse_to_agent(raw: str | bytes) -> ToAgent:
    """Parse a message the server sent; raises ProtocolError naming the field at fault."""
    return _parse(_to_agent, raw)


def dump(message: Message) -> str:
    return message.model_dump_json()
