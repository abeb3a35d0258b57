"""Types of path and query parameters that every route shares.

Database ids are SQLite/PostgreSQL BIGINTs: an id of 2^63 or more cannot exist, and
passing one to the database raises OverflowError (a 500). Bounding the parameter makes it
a 422 that names the parameter, and documents the range in the OpenAPI.
"""

from __future__ import annotations

from collections.abc import Iterable
from datetime import datetime
from typing import Annotated

from fastapi import HTTPException
from pydantic import BeforeValidator, Field

INT64_MAX = 2**63 - 1

# A row id (job, alert, API key, map version): 0 .. 2^63-1, as robot_agent.protocol.Id.
Id = Annotated[int, Field(ge=0, le=INT64_MAX)]
# A count or position in a list (offset).
Offset = Annotated[int, Field(ge=0, le=INT64_MAX)]
# A floor number or a landmark's StarGazer ID inside the map: any signed 64-bit integer.
MapNumber = Annotated[int, Field(ge=-INT64_MAX - 1, le=INT64_MAX)]


def _iso_text(value: object) -> object:
    """A timestamp parameter is ISO 8601 text (as its OpenAPI format says), not a number of
    seconds, which pydantic would otherwise take."""
    if isinstance(value, str):
        try:
            float(value)
        except ValueError:
            return value
        raise ValueError("expected an ISO 8601 date-time, e.g. 2026-12-22T08:00:00Z")
    return value


Timestamp = Annotated[datetime, BeforeValidator(_iso_text)]


def comma_list(text: str | None, allowed: Iterable[str], parameter: str) -> list[str]:
    """The values of a comma-separated query parameter (`status=queued,running`), each one
    of `allowed`; else a 422 naming the parameter and the first unknown value."""
    wanted = [value.strip() for value in (text or "").split(",") if value.strip()]
    known = set(allowed)
    unknown = [value for value in wanted if value not in known]
    if unknown:
        raise HTTPException(
            422,
            [
                {
                    "loc": ["query", parameter],
                    "msg": f"unknown {parameter} {unknown[0]!r}",
                    "type": "value_error",
                }
            ],
        )
    return wanted
