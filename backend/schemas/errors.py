"""The one error body of the REST API: `{"detail": ...}`, as FastAPI sends it.

`detail` is a message (401, 403, 404, 408, 409, and the login's 422), a list of bad fields
(FastAPI's 422, and the server's own field checks such as an unknown station), the map's
problems (422 of map edits, imports and sheets: nothing was saved), or `{"message"}` (413).
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class FieldError(BaseModel):
    """One bad part of a request: `loc` is where (`["body", "source"]`, `["path", "job_id"]`)."""

    model_config = ConfigDict(extra="allow")  # FastAPI adds `input`, `ctx`, `url`

    loc: list[str | int]
    msg: str
    type: str


class MapProblem(BaseModel):
    """A problem of a map or sheet; sheets add the `row` and `column` it is in."""

    model_config = ConfigDict(extra="allow")

    element: str = Field(description="e.g. `floor 2 / landmark 2412`, `line 4`, `row 3, column dx`")
    message: str
    row: int | None = Field(None, description="sheet row (1 = header, 0 = the whole file)")
    column: str | None = Field(None, description="sheet column")


class Problems(BaseModel):
    problems: list[MapProblem]


class Message(BaseModel):
    message: str


class ErrorResponse(BaseModel):
    detail: str | list[FieldError] | Problems | Message
