"""Users, API keys, login tokens and alerts."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, ConfigDict, Field

from backend.schemas import Text
from backend.states import Role


class LoginRequest(BaseModel):
    username: str
    password: str


class TokenResponse(BaseModel):
    access_token: str
    token_type: str = "bearer"
    role: Role
    username: str
    expires_in: int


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


class UserCreate(BaseModel):
    username: str = Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.@-]+$")
    password: str = Field(min_length=8, max_length=256)
    role: Role = Role.viewer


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


class Elevator(BaseModel):
    model_config = ConfigDict(json_schema_serialization_defaults_required=True)

    id: str
    holder: str | None = None
    job_id: int | None = None
    since: datetime | None = None
    queue: list[str] = Field(default_factory=list)
    occupants: list[str] = Field(
        default_factory=list, description="robots that report standing in the car"
    )
