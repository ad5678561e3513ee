"""The API fuzzed from its own OpenAPI document, valid and invalid requests alike: no answer is
a 5xx, every 4xx is the one-line JSON error, and answers match what the document promises."""

from __future__ import annotations

import pytest

pytest.importorskip("fastapi")
schemathesis = pytest.importorskip("schemathesis")
from hypothesis import HealthCheck, settings  # noqa: E402
from schemathesis.specs.openapi.checks import positive_data_acceptance  # noqa: E402

from vpcro.service import ServiceConfig, create_app  # noqa: E402

schema = schemathesis.openapi.from_asgi("/openapi.json", create_app(ServiceConfig()))

#: Requests the document cannot tell apart from good ones are refused on meaning, not form: a
#: node id or vehicle name the network or library does not have is well-formed but a 422.
EXCLUDED = [positive_data_acceptance]


@schema.parametrize()
@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=list(HealthCheck))
def test_fuzzed_requests(case):
    response = case.call()
    case.validate_response(response, excluded_checks=EXCLUDED)  # includes not_a_server_error
    assert response.status_code < 500
    if response.status_code >= 400:
        doc = response.json()
        assert set(doc) == {"error", "detail"} and "\n" not in doc["detail"], doc
