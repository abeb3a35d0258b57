"""The official VDA 5050 2.1.0 JSON schemas (MIT, VDA; unchanged copies in `schemas/`),
compiled once; every message the master control sends or accepts is checked with them."""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cache
from importlib.resources import files
from typing import Any, Literal

from jsonschema import Draft202012Validator
from jsonschema.exceptions import best_match

VERSION = "2.1.0"
MAJOR = "v2"
Topic = Literal["order", "instantActions", "state", "visualization", "connection", "factsheet"]
TOPICS: tuple[Topic, ...] = (
    "order",
    "instantActions",
    "state",
    "visualization",
    "connection",
    "factsheet",
)


@dataclass(frozen=True, slots=True)
class SchemaProblem:
    """Why a message does not follow its topic's schema: where (a JSON path) and what."""

    path: str
    message: str

    def __str__(self) -> str:
        return f"{self.path}: {self.message}"


@cache
def validator(topic: Topic) -> Draft202012Validator:
    """The compiled validator of `topic` (built on first use, then shared)."""
    text = files("backend.vda5050").joinpath("schemas", VERSION, f"{topic}.schema").read_text()
    schema = json.loads(text)
    Draft202012Validator.check_schema(schema)
    return Draft202012Validator(schema)


def problem(topic: Topic, message: Any) -> SchemaProblem | None:
    """The most relevant schema violation of `message` on `topic`, or None if it is valid."""
    error = best_match(validator(topic).iter_errors(message))
    if error is None:
        return None
    return SchemaProblem(error.json_path, error.message[:300])


def check(topic: Topic, message: Any) -> None:
    """Raise ValueError naming the JSON path if `message` does not follow the schema (for
    what the master control itself sends: a violation there is a bug, never sent)."""
    found = problem(topic, message)
    if found is not None:
        raise ValueError(f"VDA 5050 {topic} message is invalid at {found}")
