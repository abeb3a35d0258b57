"""Pydantic schemas of the REST and events API (kept apart from the SQLAlchemy tables)."""

from typing import Annotated

from pydantic import AfterValidator


def _no_nul(value: str) -> str:
    # PostgreSQL refuses NUL in text; refused on every backend, so both behave alike.
    if "\x00" in value:
        raise ValueError("must not contain a NUL character")
    return value


NoNul = AfterValidator(_no_nul)
# A string stored in a text column; give its `max_length` (the column's) with Field.
Text = Annotated[str, NoNul]
