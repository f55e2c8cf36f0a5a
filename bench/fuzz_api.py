"""Fuzzing: schemathesis-generated requests against every operation of a running StartLab's
OpenAPI schema, as a coach of the demo team (issue 18, item 5).

A fresh `startlab up` (embedded default, demo data); for each operation, N requests drawn by
hypothesis from its schema (path ids, query strings and JSON bodies, valid and not) sent with
the demo coach's token. Prints the requests sent, the answers by status class, every 5xx (the
target is none) and the answers that do not match the schema's documented responses.
`POST /api/auth/logout` is left out (it would revoke the token the run uses).

    OMP_NUM_THREADS=1 .venv/bin/python bench/fuzz_api.py [--per-operation 45] [--seed 1]
"""

from __future__ import annotations

import argparse
import collections
import sys
import tempfile
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.test_up import CRED_LINE, URL_LINE, Up  # noqa: E402

SKIP = {("POST", "/api/auth/logout")}


def _checks() -> tuple:
    from schemathesis.checks import not_a_server_error
    from schemathesis.specs.openapi.checks import (
        content_type_conformance,
        response_schema_conformance,
        status_code_conformance,
    )

    return (
        not_a_server_error,
        status_code_conformance,
        content_type_conformance,
        response_schema_conformance,
    )


def fuzz(url: str, token: str, per_operation: int, seed: int) -> dict:
    import hypothesis
    import schemathesis
    from hypothesis import HealthCheck, Phase, given

    # FastAPI writes OpenAPI 3.1; schemathesis 3 reads it as 3.0 (what it fully supports)
    schema = schemathesis.from_uri(f"{url}/openapi.json", base_url=url, force_schema_version="30")
    headers = {"Authorization": f"Bearer {token}"}
    statuses: collections.Counter = collections.Counter()
    errors: list[str] = []
    mismatches: collections.Counter = collections.Counter()
    sent = [0]
    checks = _checks()
    for result in schema.get_all_operations():
        op = result.ok()
        if (op.method.upper(), op.path) in SKIP:
            continue
        name = f"{op.method.upper()} {op.path}"
        check = _checker(name, headers, checks, sent, statuses, errors, mismatches)
        settings = hypothesis.settings(
            max_examples=per_operation,
            deadline=None,
            database=None,
            phases=[Phase.generate],
            suppress_health_check=list(HealthCheck),
        )
        hypothesis.seed(seed)(settings(given(case=op.as_strategy())(check)))()
    return {"sent": sent[0], "statuses": statuses, "errors": errors, "mismatches": mismatches}


def _checker(name, headers, checks, sent, statuses, errors, mismatches):  # noqa: ANN001, ANN202
    """The test body for one operation: send the case, count its answer."""

    def check(case) -> None:  # noqa: ANN001
        response = case.call(headers=headers, timeout=60)
        sent[0] += 1
        statuses[f"{response.status_code // 100}xx"] += 1
        if response.status_code >= 500:
            errors.append(f"{name} -> {response.status_code}")
            if sum(e.startswith(name) for e in errors) == 1:  # how to send it again
                print(f"5xx: {case.as_curl_command()}", file=sys.stderr)
        try:  # every check but ignored_auth (it re-sends with our token; tests/test_auth.py
            # checks every route refuses a request without one)
            case.validate_response(response, checks=checks)
        except Exception as exc:  # noqa: BLE001 - counted, not fatal
            text = str(exc).strip()
            first = text.splitlines()[0][:90] if text else type(exc).__name__
            mismatches[f"{name}: {first}"] += 1

    return check


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--per-operation", type=int, default=45)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    up = Up(Path(tempfile.mkdtemp()) / "data")
    try:
        url = up.wait_for(URL_LINE).group(1).rstrip("/")
        email, password = up.wait_for(CRED_LINE).groups()
        token = httpx.post(
            f"{url}/api/auth/login", json={"email": email, "password": password}
        ).json()["access_token"]
        t0 = time.perf_counter()
        out = fuzz(url, token, args.per_operation, args.seed)
        took = time.perf_counter() - t0
    finally:
        up.ctrl_c()
    by_status = dict(sorted(out["statuses"].items()))
    print(f"requests: {out['sent']} in {took:.0f} s; by status: {by_status}")
    print(f"5xx: {len(out['errors'])}")
    for e in collections.Counter(out["errors"]).most_common():
        print(f"  {e[1]} x {e[0]}")
    print(f"answers not matching the schema: {sum(out['mismatches'].values())}")
    for text, n in out["mismatches"].most_common(25):
        print(f"  {n} x {text}")


if __name__ == "__main__":
    main()
