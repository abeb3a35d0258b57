"""Map versions and stations."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from backend.schemas import Text


class MapVersionInfo(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    version: int
    created_at: datetime
    created_by: str = ""
    note: str = ""


class MapVersion(MapVersionInfo):
    building: dict[str, Any]


class MapSave(BaseModel):
    building: dict[str, Any] = Field(description="a building; its schema is GET /map/schema")
    note: Text = Field("", max_length=2000)


class Problem(BaseModel):
    element: str
    message: str


class Station(BaseModel):
    id: str
    name: str
    floor: int
    kind: str
    node: str
