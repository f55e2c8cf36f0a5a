"""Job round trip: POST /api/jobs (nlp-demo) → worker → status `succeeded`, on both brokers.

Prints median and p95 latency of N sequential jobs per backend. Run:
    .venv/bin/python bench/bench_job_roundtrip.py [N]
PostgreSQL + Redis at 127.0.0.1 are used when reachable.
"""

from __future__ import annotations

import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fastapi.testclient import TestClient  # noqa: E402

from backend.app import create_app
from backend.auth.users import create_user, get_or_create_team  # noqa: E402
from backend.db.engine import session_scope  # noqa: E402
from backend.db.migrate import upgrade  # noqa: E402
from backend.embedded.redis import redis_command, wait_until_ready
from tests.conftest import (  # noqa: E402
    PG_ADMIN_URL,
    TEST_REDIS_URL,
    _create_pg_database,
    _drop_pg_database,
    make_settings,
    start_worker,
    stop_process_group,
)


def run(settings, n: int) -> list[float]:  # noqa: ANN001
    upgrade(settings.effective_database_url)
    with session_scope(settings.effective_database_url) as db:
        create_user(db, get_or_create_team(db, "bench"), "b@example.org", "bench-password")
    worker = start_worker(settings, settings.data_dir / "worker.log")
    try:
        with TestClient(create_app(settings)) as c:
            tok = c.post(
                "/api/auth/login", json={"email": "b@example.org", "password": "bench-password"}
            )
            h = {"Authorization": f"Bearer {tok.json()['access_token']}"}
            times = []
            for i in range(n + 3):
                t0 = time.perf_counter()
                jid = c.post("/api/jobs", json={"kind": "nlp-demo"}, headers=h).json()["id"]
                while c.get(f"/api/jobs/{jid}", headers=h).json()["status"] != "succeeded":
                    time.sleep(0.002)
                if i >= 3:  # first jobs import CasADi in the pool process
                    times.append(time.perf_counter() - t0)
            return times
    finally:
        stop_process_group(worker)


def report(name: str, times: list[float]) -> None:
    ms = sorted(t * 1e3 for t in times)
    p95 = ms[min(len(ms) - 1, int(0.95 * len(ms)))]
    print(f"{name:28s} n={len(ms):3d}  median {statistics.median(ms):7.1f} ms  p95 {p95:7.1f} ms")


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 30
    print(
        f"machine: {platform.node()} {platform.machine()}, "
        f"{os.cpu_count()} cores, "
        f"python {platform.python_version()}, {time.strftime('%Y-%m-%d')}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        s = make_settings(DATA_DIR=tmp, STARTLAB_QUEUE=f"bench-{uuid.uuid4().hex[:6]}")
        s.run_dir.mkdir(parents=True)
        redis = subprocess.Popen(
            redis_command(s.redis_socket, Path(tmp) / "redis"), stdout=subprocess.DEVNULL
        )
        wait_until_ready(s.redis_socket, redis)
        try:
            report("SQLite + embedded Redis", run(s, n))
        finally:
            redis.terminate()
    try:
        url = _create_pg_database()
    except Exception as exc:  # noqa: BLE001
        print(f"PostgreSQL at {PG_ADMIN_URL} not reachable: {exc}")
        return
    try:
        with tempfile.TemporaryDirectory() as tmp:
            s = make_settings(
                DATABASE_URL=url,
                REDIS_URL=TEST_REDIS_URL,
                DATA_DIR=tmp,
                STARTLAB_ENV="dev",
                STARTLAB_QUEUE=f"bench-{uuid.uuid4().hex[:6]}",
            )
            report("PostgreSQL + Redis (TCP)", run(s, n))
    finally:
        _drop_pg_database(url)


if __name__ == "__main__":
    main()
