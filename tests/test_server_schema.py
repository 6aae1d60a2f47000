"""schemathesis against the app's own OpenAPI document on the real server: bounded, and no 5xx.

(schemathesis' pytest plugin does not work with this pytest version, so each operation runs its
own hypothesis loop over the operation's case strategy.)
"""

from __future__ import annotations

from typing import Any

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import content_type_conformance, status_code_conformance
from server_fixtures import RunningServer, server  # noqa: F401  (pytest fixture)

from server.app import create_app
from server.settings import Settings


def _operations() -> list[tuple[str, str]]:
    doc: dict[str, Any] = create_app(Settings(workers=1)).openapi()  # no lifespan: no pool
    return [(method.upper(), path) for path, item in doc["paths"].items() for method in item]


@pytest.fixture(scope="module")
def api_schema(server: RunningServer) -> Any:  # noqa: F811
    return schemathesis.openapi.from_url(server.url + "/openapi.json")


@pytest.mark.parametrize(("method", "path"), _operations(), ids=lambda v: str(v))
def test_no_server_errors(api_schema: Any, server: RunningServer, method: str, path: str) -> None:  # noqa: F811
    operation = api_schema[path][method]

    @given(case=operation.as_strategy())
    @settings(max_examples=10, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
    def check(case: Any) -> None:
        case.call_and_validate(
            base_url=server.url,
            checks=[not_a_server_error, status_code_conformance, content_type_conformance],
            timeout=30,
        )

    check()
