"""The OpenAPI contract, checked by schemathesis against a real server (security issue item 9).

Every operation gets positive and negative examples (derandomized: the same cases on every
run) sent with an admin token to a `labfleet serve` process; every default check must pass:
no 5xx, only documented status codes, and every body matching its documented schema.

Two settings say what the API means to do: unknown query parameters are ignored (so
schemathesis sends none), and a schema-valid request may still be 422 (the map, job and
sheet routes check domain rules no schema states: unique ids, reachable stations, ...).

The schema is generated in-process at collection (pytest 9 cannot use schemathesis's lazy
fixture loader); the test also checks that the server serves this same schema.
"""

from __future__ import annotations

import json
import os
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import pytest

schemathesis = pytest.importorskip("schemathesis")

from hypothesis import HealthCheck, settings  # noqa: E402
from schemathesis.config._checks import (  # noqa: E402
    POSITIVE_DATA_ACCEPTANCE_EXPECTED_STATUSES,
    PositiveDataAcceptanceConfig,
)

from backend.main import create_app  # noqa: E402
from backend.settings import Settings  # noqa: E402
from labfleet_cli.stack import Stack  # noqa: E402

# 46 operations x 10: about a minute on the 2-core CI machine; set more for a deeper search.
EXAMPLES_PER_OPERATION = int(os.environ.get("LABFLEET_CONTRACT_EXAMPLES", "10"))


def openapi_spec() -> dict:
    settings_ = Settings(
        environment="test",
        secret_key="openapi-only",
        live_view_enabled=False,
        frontend_dir=Path("/nonexistent"),
    )
    return create_app(settings_).openapi()


SPEC = openapi_spec()
schema = schemathesis.openapi.from_dict(SPEC)
schema.config.generation.update(
    modes=["positive", "negative"],
    max_examples=EXAMPLES_PER_OPERATION,
    deterministic=True,
    allow_extra_parameters=False,
)
schema.config.checks.positive_data_acceptance = PositiveDataAcceptanceConfig(
    expected_statuses=[*POSITIVE_DATA_ACCEPTANCE_EXPECTED_STATUSES, "422"]
)


# `POST /auth/logout` ends the login it is called with: each call gets one of these
# (logged in before the run: failed logins the run provokes lock the address out).
LOGOUT_LOGINS = 8
LOGOUT_USER = ("contract-logout", "logged-out-many-times-1")


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    with Stack(Path(tmp_path_factory.mktemp("contract")) / "run") as stack:
        stack.env["LABFLEET_LIVE_VIEW_ENABLED"] = "false"
        # Schemathesis tries every operation with bad credentials on purpose; the door must
        # not close on it (tests/api/test_login_throttle.py tests the door).
        stack.env["LABFLEET_OFFENDER_FAILURES"] = "0"
        stack.start_server()
        username, password = LOGOUT_USER
        stack.api("POST", "/users", {"username": username, "password": password})
        stack.logout_tokens = [stack.login(username, password) for _ in range(LOGOUT_LOGINS)]
        yield stack


def test_the_server_serves_the_schema_under_test(server: Stack) -> None:
    with urllib.request.urlopen(server.base_url + "/openapi.json", timeout=30) as response:
        assert json.load(response) == SPEC


@schema.parametrize()
@settings(deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
def test_operation_conforms(case, server: Stack) -> None:
    token = server.admin_token()
    if case.operation.path == "/api/v1/auth/logout":
        token = server.logout_tokens.pop() if server.logout_tokens else "used-up"
    case.call_and_validate(base_url=server.base_url, headers={"Authorization": f"Bearer {token}"})
