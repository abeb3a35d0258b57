"""Error responses in the OpenAPI: every status a route can answer, with the body it sends.

Routes declare the errors they raise themselves (`responses=errors(404, 409)`). The ones
that come from dependencies, FastAPI or the middleware are added to the generated OpenAPI
by `document_errors`: 401 where a credential is needed, 403 where a role above viewer is,
400 where a multipart body is parsed, 422 wherever there is a parameter or body (FastAPI's
own 422 schema is replaced: map routes answer 422 with problems, not fields). Every error
has the one body `ErrorResponse`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, get_args

from fastapi import APIRouter, FastAPI, Request, Response
from fastapi.dependencies.models import Dependant
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from fastapi.routing import APIRoute
from pydantic.json_schema import models_json_schema
from starlette.routing import compile_path

from backend.api import deps
from backend.fleet.events import EventBatch, Snapshot
from backend.schemas.admin import LoginRequest
from backend.schemas.errors import ErrorResponse

DESCRIPTIONS = {
    400: "The request body cannot be parsed (a broken multipart body)",
    401: "No credential, or an invalid or expired one",
    403: "The credential's role may not do this",
    404: "No such element",
    408: "The request body did not arrive in time",
    409: "Conflicts with the element's state",
    413: "The request body or file is too large",
    422: "A parameter, field or file is invalid; nothing was changed",
    429: "Too many failed attempts: wait for `Retry-After` seconds",
}
ERROR_REF = {"$ref": "#/components/schemas/ErrorResponse"}

# The role checks behind the Annotated principals of deps (viewer is every role: no 403).
_ROLE_CHECKS = {
    get_args(alias)[1].dependency for alias in (deps.Operator, deps.MapEditor, deps.Admin)
}
_CREDENTIAL_CHECKS = {deps.get_principal, deps.get_robot_id}

# POST /auth/token reads its body itself (JSON or the OAuth2 password form).
_LOGIN_FORM = {
    "type": "object",
    "required": ["username", "password"],
    "properties": {"username": {"type": "string"}, "password": {"type": "string"}},
}
LOGIN_BODY = {
    "required": True,
    "content": {
        "application/json": {"schema": {"$ref": "#/components/schemas/LoginRequest"}},
        "application/x-www-form-urlencoded": {"schema": _LOGIN_FORM},
    },
}
# Errors of routes whose files others own (backend/api/routes/auth.py): path, method -> codes.
OWN_ERRORS = {("/api/v1/auth/token", "post"): (401, 422, 429)}


def errors(*codes: int) -> dict[int | str, dict[str, Any]]:
    """`responses=` for a route that answers these error statuses itself."""
    return {code: {"model": ErrorResponse, "description": DESCRIPTIONS[code]} for code in codes}


def _calls(dependant: Dependant) -> set[Any]:
    found = {dependant.call}
    for sub in dependant.dependencies:
        found |= _calls(sub)
    return found


def _error_response(code: int) -> dict[str, Any]:
    return {
        "description": DESCRIPTIONS[code],
        "content": {"application/json": {"schema": ERROR_REF}},
    }


def _add_components(schema: dict[str, Any]) -> None:
    """The error body, the login body, and the frames of the events websocket (which no
    route returns, so FastAPI would leave them out; the web app's types come from here)."""
    _, definitions = models_json_schema(
        [
            (ErrorResponse, "serialization"),
            (LoginRequest, "validation"),
            (Snapshot, "serialization"),
            (EventBatch, "serialization"),
        ],
        ref_template="#/components/schemas/{model}",
    )
    components = schema.setdefault("components", {}).setdefault("schemas", {})
    for name, definition in definitions.get("$defs", {}).items():
        components.setdefault(name, definition)
    components["EventFrame"] = {
        "description": "A frame of the events websocket (GET /api/v1/events upgraded)",
        "oneOf": [
            {"$ref": "#/components/schemas/Snapshot"},
            {"$ref": "#/components/schemas/EventBatch"},
        ],
        "discriminator": {
            "propertyName": "type",
            "mapping": {
                "snapshot": "#/components/schemas/Snapshot",
                "events": "#/components/schemas/EventBatch",
            },
        },
    }


def add_error_responses(
    schema: dict[str, Any], routers: Sequence[APIRouter], prefix: str
) -> dict[str, Any]:
    """Document in `schema` (an OpenAPI dict) the errors each route of `routers` can answer.

    `prefix` is where the routers are included (`/api/v1`).
    """
    _add_components(schema)
    routes = [r for router in routers for r in router.routes if isinstance(r, APIRoute)]
    for route in routes:
        if not route.include_in_schema:
            continue
        calls = _calls(route.dependant)
        path = prefix + route.path_format
        for method in (m.lower() for m in route.methods):
            operation = schema["paths"].get(path, {}).get(method)
            if operation is None:
                continue
            if (path, method) == ("/api/v1/auth/token", "post"):
                operation["requestBody"] = LOGIN_BODY
            codes = set(OWN_ERRORS.get((path, method), ()))
            if calls & _CREDENTIAL_CHECKS:
                codes.add(401)
            if calls & _ROLE_CHECKS:
                codes.add(403)
            body = operation.get("requestBody", {}).get("content", {})
            if "multipart/form-data" in body:
                codes.add(400)
            if operation.get("parameters") or body:
                codes.add(422)
            if body:
                codes |= {408, 413}  # backend.middleware.RequestGuard
            responses = operation.setdefault("responses", {})
            for code in sorted(codes):
                if code == 422 or str(code) not in responses:
                    responses[str(code)] = _error_response(code)
    return schema


def method_not_allowed(
    routers: Sequence[APIRouter], prefix: str
) -> Callable[[Request, Exception], Response]:
    """A 405 handler whose `Allow` names every method of the path, not only one route's.

    (Starlette answers a path's other method with the first route that matched it.)
    """
    table = [
        (compile_path(prefix + route.path)[0], route.methods)
        for router in routers
        for route in router.routes
        if isinstance(route, APIRoute)
    ]

    def handler(request: Request, exc: Exception) -> Response:
        path = request.url.path
        allowed = sorted({m for regex, methods in table if regex.match(path) for m in methods})
        headers = {"Allow": ", ".join(allowed)} if allowed else dict(getattr(exc, "headers", {}))
        return JSONResponse({"detail": "Method Not Allowed"}, status_code=405, headers=headers)

    return handler


def document_errors(app: FastAPI, routers: Sequence[APIRouter], prefix: str) -> None:
    """Make `app.openapi()` document every error response (see the module docstring)."""
    generate = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            app.openapi_schema = add_error_responses(generate(), routers, prefix)
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
    app.add_exception_handler(405, method_not_allowed(routers, prefix))


SECRET_FIELDS = ("password", "token", "secret")


async def validation_failed(request: Request, exc: RequestValidationError) -> JSONResponse:
    """FastAPI's 422 for a request that does not validate, except that the value of a
    password or token field is never sent back (a refused password is still a password)."""
    errors = [
        {k: v for k, v in error.items() if k != "input"}
        if any(word in str(part) for part in error.get("loc", ()) for word in SECRET_FIELDS)
        else error
        for error in exc.errors()
    ]
    return JSONResponse(status_code=422, content={"detail": jsonable_encoder(errors)})
