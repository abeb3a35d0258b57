"""Map versions and stations."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, field_validator

from backend.schemas import Text


class MapVersionInfo(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    version: int
    created_at: datetime
    created_by: str = ""
    note: str = ""
    forced_by: str | None = Field(
        None, description="who saved this version past the problems in `overrides` (force)"
    )
    overrides: list[str] = Field(
        default_factory=list, description="each problem the save was forced past, as named"
    )

    @field_validator("overrides", mode="before")
    @classmethod
    def _none_is_empty(cls, value: object) -> object:
        return [] if value is None else value


class MapVersion(MapVersionInfo):
    building: dict[str, Any]


class MapSave(BaseModel):
    building: dict[str, Any] = Field(description="a building; its schema is GET /map/schema")
    note: Text = Field("", max_length=2000)


class Problem(BaseModel):
    element: str
    message: str
    override: bool = Field(
        False,
        description="a map editor may save past this problem with `force=true` (a survey "
        "measurement that does not fit, a stretch out of landmark view); the others make "
        "the map unusable",
    )


class Station(BaseModel):
    id: str
    name: str
    floor: int
    kind: str
    node: str
