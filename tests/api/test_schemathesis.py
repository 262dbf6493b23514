"""Bad input, property-based: schemathesis walks the OpenAPI document of a real running service
and sends generated requests to every operation, signed in as an admin (a session cookie and
its CSRF token): no 5xx, every answer's status code documented and its body valid against the
documented schema (issue 8, "bad input")."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis.specs.openapi.checks import positive_data_acceptance

from tests.api.server import login, running_service

# Excluded check: positive_data_acceptance ("a schema-valid request must succeed"). Rules a JSON
# schema cannot say are enforced on purpose — a target force above what the configured
# ceiling allows, an unknown patient, a weak password, a command the state machine refuses
# (409) — and answered with a documented 4xx problem, which every other check still verifies.
#: signing out would end the run's own session; the event stream and its long poll wait by
#: design (tests/api/test_fit_over_http.py covers them)
EXCLUDED = {("POST", "/api/v1/auth/logout"), ("GET", "/api/v1/events"),
            ("GET", "/api/v1/events/next")}


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    with running_service(Path(tmp_path_factory.mktemp("fuzz"))) as base:
        yield base


@pytest.fixture(scope="module")
def auth(service: str) -> dict[str, str]:
    client, csrf = login(service)
    cookie = client.cookies.get("shieldcare_session")
    assert cookie
    return {"Cookie": f"shieldcare_session={cookie}", **csrf}


def test_no_server_error_and_answers_match_the_schema(service: str, auth: dict[str, str]) -> None:
    # schemathesis's own pytest plugin does not load with this pytest: drive it by hand, one
    # hypothesis run per operation over the operation's request strategy
    schema = schemathesis.openapi.from_url(f"{service}/openapi.json")
    checked = 0
    for result in schema.get_all_operations():
        op = result.ok()  # type: ignore[union-attr]  # an invalid operation raises here
        if (op.method.upper(), op.path) in EXCLUDED:
            continue

        @settings(max_examples=8, deadline=None, derandomize=True, database=None,
                  suppress_health_check=list(HealthCheck))
        @given(case=op.as_strategy())
        def run(case: Any) -> None:
            case.call_and_validate(headers=auth, excluded_checks=[positive_data_acceptance])

        run()
        checked += 1
    assert checked >= 30
