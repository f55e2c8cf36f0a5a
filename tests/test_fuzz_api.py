"""A small schemathesis run in-process (the full one is bench/fuzz_api.py): generated requests
to every API operation as a coach answer no 5xx, with documented status codes and content
types. Login and logout are left out: they would lock or revoke what the session's other
tests use (the bench covers them against a running StartLab)."""

from __future__ import annotations

import pytest

SKIP = {
    ("POST", "/api/auth/logout"),
    ("POST", "/api/auth/login"),
    ("GET", "/api/health"),  # 503 while no worker runs is its answer (tests/test_up.py)
}


def test_generated_requests_get_no_server_error(app, coach):
    import hypothesis
    import schemathesis
    from hypothesis import HealthCheck, Phase, given
    from schemathesis.checks import not_a_server_error
    from schemathesis.specs.openapi.checks import (
        content_type_conformance,
        status_code_conformance,
    )

    schema = schemathesis.from_asgi("/openapi.json", app, force_schema_version="30")
    checks = (not_a_server_error, status_code_conformance, content_type_conformance)
    failures, sent = [], [0]

    def make(name: str):  # noqa: ANN202
        def check(case) -> None:  # noqa: ANN001
            response = case.call(headers=coach.headers)
            sent[0] += 1
            try:
                case.validate_response(response, checks=checks)
            except AssertionError as exc:
                failures.append(
                    f"{name}: {str(exc).strip().splitlines()[0]} ({response.status_code})"
                )

        return check

    settings = hypothesis.settings(
        max_examples=4,
        deadline=None,
        database=None,
        phases=[Phase.generate],
        suppress_health_check=list(HealthCheck),
    )
    for result in schema.get_all_operations():
        op = result.ok()
        if (op.method.upper(), op.path) in SKIP:
            continue
        hypothesis.seed(7)(settings(given(case=op.as_strategy())(make(f"{op.method} {op.path}"))))()
    assert sent[0] > 150
    if failures:
        pytest.fail("\n".join(sorted(set(failures))[:30]))
