"""Users, API keys, login tokens and alerts."""

from __future__ import annotations

from datetime import datetime
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, computed_field, field_validator
from pydantic_core import PydanticCustomError

from backend.schemas import Text
from backend.security import password_problem
from backend.states import Role, Severity, alert_severity


class LoginRequest(BaseModel):
    username: str
    password: str


class TokenResponse(BaseModel):
    access_token: str = Field(description="for `Authorization: Bearer`; lives minutes")
    token_type: str = "bearer"
    role: Role
    username: str
    expires_in: int = Field(description="seconds the access token lives")
    refresh_token: str = Field(description="for `POST /auth/refresh`; works once")
    refresh_expires_in: int = Field(description="seconds until the login ends")


class WsTicket(BaseModel):
    ticket: str = Field(description="for `?ticket=` of one websocket; single use")
    expires_in: int = Field(description="seconds it stays valid")


class Me(BaseModel):
    username: str
    role: Role
    kind: str = Field(description="user or api_key")


class User(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    username: str
    role: Role
    created_at: datetime


def _policy(password: str, username: str) -> str:
    """`password` if it keeps the password policy, else a 422 naming the rule it breaks."""
    problem = password_problem(password, username)
    if problem is not None:
        raise PydanticCustomError("password_policy", problem)
    return password


class UserUpdate(BaseModel):
    role: Role = Field(description="the user's new role; effective at their next request")


class UserCreate(BaseModel):
    username: str = Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.@-]+$")
    password: str = Field(
        max_length=256,
        description="at least 12 characters, not a common password, not containing the username",
    )
    role: Role = Role.viewer

    @field_validator("password")
    @classmethod
    def _password_policy(cls, password: str, info: ValidationInfo) -> str:
        return _policy(password, info.data.get("username", ""))


class RefreshRequest(BaseModel):
    refresh_token: str = Field(max_length=256)


class PasswordChange(BaseModel):
    current_password: str = Field(max_length=256)
    new_password: str = Field(max_length=256, description="the password policy applies")


class ApiKey(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    name: str
    prefix: str
    role: Role
    created_at: datetime
    revoked_at: datetime | None = None


class ApiKeyCreate(BaseModel):
    name: Text = Field(min_length=1, max_length=128)


class ApiKeyCreated(BaseModel):
    id: int
    name: str
    key: str = Field(description="shown once")


class Alert(BaseModel):
    model_config = ConfigDict(
        from_attributes=True, json_schema_serialization_defaults_required=True
    )

    id: int
    kind: str
    message: str
    robot_id: str | None = None
    job_id: int | None = None
    created_at: datetime
    acknowledged_at: datetime | None = None
    acknowledged_by: str | None = None

    @computed_field  # type: ignore[prop-decorator]
    @property
    def severity(self) -> Severity:
        return alert_severity(self.kind)


class ElevatorFailure(BaseModel):
    ts: datetime
    detail: str
    job_id: int | None = None


class Elevator(BaseModel):
    model_config = ConfigDict(json_schema_serialization_defaults_required=True)

    id: str
    car_floor: int | None = Field(None, description="where its controller says the car is")
    door: str | None = Field(None, description="open, closed, opening or closing")
    moving: bool | None = None
    controller: Literal["ok", "offline", "none", "unknown"] = Field(
        "unknown", description="its controller answers (ok), does not (offline), is none"
    )
    controller_error: str | None = None
    checked_at: datetime | None = Field(None, description="when its controller was asked")
    failures: list[ElevatorFailure] = Field(
        default_factory=list, description="its last failures, newest first"
    )
    holder: str | None = None
    job_id: int | None = None
    since: datetime | None = None
    queue: list[str] = Field(default_factory=list)
    occupants: list[str] = Field(
        default_factory=list, description="robots that report standing in the car"
    )
    out_of_service: bool = Field(
        False, description="an admin took it out of service: jobs needing it wait"
    )
    service_reason: str | None = None
    service_by: str | None = None
    service_since: datetime | None = None


class ElevatorOutOfService(BaseModel):
    model_config = ConfigDict(extra="forbid")

    reason: Text = Field(
        min_length=1, max_length=256, description="shown on the panel and on the waiting jobs"
    )
