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


def fuzz(url: str, token: str, per_operation: int, seed: int) -> dict:
    import hypothesis
    import schemathesis
    from hypothesis import HealthCheck, Phase, given

    schema = schemathesis.from_uri(f"{url}/openapi.json", base_url=url)
    headers = {"Authorization": f"Bearer {token}"}
    statuses: collections.Counter = collections.Counter()
    errors: list[str] = []
    mismatches: collections.Counter = collections.Counter()
    sent = [0]
    for result in schema.get_all_operations():
        op = result.ok()
        if (op.method.upper(), op.path) in SKIP:
            continue

        @hypothesis.settings(
            max_examples=per_operation,
            deadline=None,
            derandomize=False,
            database=None,
            phases=[Phase.generate],
            suppress_health_check=list(HealthCheck),
        )
        @hypothesis.seed(seed)
        @given(case=op.as_strategy())
        def run(case, op=op) -> None:  # noqa: ANN001
            response = case.call(headers=headers, timeout=60)
            sent[0] += 1
            statuses[f"{response.status_code // 100}xx"] += 1
            if response.status_code >= 500:
                errors.append(f"{op.method.upper()} {op.path} -> {response.status_code}")
            try:
                case.validate_response(response)
            except Exception as exc:  # noqa: BLE001 - counted, not fatal
                first = (
                    str(exc).strip().splitlines()[0][:90]
                    if str(exc).strip()
                    else type(exc).__name__
                )
                mismatches[f"{op.method.upper()} {op.path}: {first}"] += 1

        run()
    return {"sent": sent[0], "statuses": statuses, "errors": errors, "mismatches": mismatches}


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
