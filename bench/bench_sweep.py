"""Sweep speed-up: the same 8-point sweep with one worker process, then with two.

Each grid point is a chained-Rosenbrock solve (IPOPT, ~5 s at n = 1200); SQLite + embedded Redis.
    .venv/bin/python bench/bench_sweep.py [points] [size]
"""

from __future__ import annotations

import os
import platform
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
from tests.conftest import make_settings, start_worker, stop_process_group  # noqa: E402


def run_sweep(n_workers: int, points: int, size: int) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        s = make_settings(DATA_DIR=tmp, STARTLAB_QUEUE=f"sweep-{uuid.uuid4().hex[:6]}")
        s.run_dir.mkdir(parents=True)
        redis = subprocess.Popen(
            redis_command(s.redis_socket, Path(tmp) / "redis"), stdout=subprocess.DEVNULL
        )
        wait_until_ready(s.redis_socket, redis)
        upgrade(s.effective_database_url)
        with session_scope(s.effective_database_url) as db:
            create_user(db, get_or_create_team(db, "b"), "b@example.org", "bench-password")
        workers = [start_worker(s, Path(tmp) / f"w{i}.log") for i in range(n_workers)]
        try:
            with TestClient(create_app(s)) as c:
                tok = c.post(
                    "/api/auth/login", json={"email": "b@example.org", "password": "bench-password"}
                )
                h = {"Authorization": f"Bearer {tok.json()['access_token']}"}
                grid = {"x0": [-1.2 - 0.01 * i for i in range(points)]}
                t0 = time.perf_counter()
                sid = c.post(
                    "/api/jobs",
                    headers=h,
                    json={
                        "kind": "sweep",
                        "settings": {"kind": "nlp-demo", "base": {"size": size}, "grid": grid},
                    },
                ).json()["id"]
                while c.get(f"/api/jobs/{sid}", headers=h).json()["status"] == "running":
                    time.sleep(0.05)
                return time.perf_counter() - t0
        finally:
            for w in workers:
                stop_process_group(w)
            redis.terminate()


def main() -> None:
    points = int(sys.argv[1]) if len(sys.argv) > 1 else 8
    size = int(sys.argv[2]) if len(sys.argv) > 2 else 1200
    print(
        f"machine: {platform.node()} {platform.machine()}, {os.cpu_count()} cores, "
        f"python {platform.python_version()}, {time.strftime('%Y-%m-%d')}"
    )
    one = run_sweep(1, points, size)
    two = run_sweep(2, points, size)
    print(
        f"sweep of {points} points (chained Rosenbrock, n = {size}): 1 worker {one:.1f} s, "
        f"2 workers {two:.1f} s, speed-up {one / two:.2f}x"
    )


if __name__ == "__main__":
    main()
