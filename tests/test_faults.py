"""Faults (issue 18, item 6): a queued job survives a Redis that lost its data, and a small run
of bench/bench_faults.py (killed workers, Redis and PostgreSQL restarts) loses and duplicates
nothing."""

from __future__ import annotations

import importlib.util
import shutil
import sys
import time
import uuid
from pathlib import Path

import pytest

from tests.conftest import FAST_LEASES, make_settings, start_worker, stop_process_group

ROOT = Path(__file__).resolve().parents[1]


def load_bench():
    spec = importlib.util.spec_from_file_location(
        "bench_faults", ROOT / "bench" / "bench_faults.py"
    )
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # its dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


needs_servers = pytest.mark.skipif(
    shutil.which("redis-server") is None, reason="needs redis-server (Debian's redis-server)"
)


@needs_servers
def test_a_job_queued_when_redis_lost_its_data_still_runs(tmp_path):
    """The queue of a Redis that keeps nothing on disk is gone after a restart; the job row is
    still `queued` and the workers' reaper must send it again."""
    from fastapi.testclient import TestClient

    from backend.app import create_app
    from backend.db.migrate import upgrade
    from tests.conftest import TeamUser

    bench = load_bench()
    redis = bench.Redis(tmp_path, "none")
    settings = make_settings(
        DATA_DIR=str(tmp_path / "data"),
        REDIS_URL=redis.url,
        STARTLAB_QUEUE=f"lost-{uuid.uuid4().hex[:6]}",
        STARTLAB_ENV="dev",
        **FAST_LEASES,
    )
    upgrade(settings.effective_database_url)
    worker = None
    try:
        with TestClient(create_app(settings)) as client:
            coach = TeamUser(client, settings, "coach")
            r = client.post("/api/jobs", json={"kind": "nlp-demo"}, headers=coach.headers)
            assert r.status_code == 202, r.text
            job_id = r.json()["id"]
            redis.stop()  # no worker has taken the message: it dies with the broker
            redis.start()
            worker = start_worker(settings, tmp_path / "worker.log")
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:
                job = client.get(f"/api/jobs/{job_id}", headers=coach.headers).json()
                if job["status"] not in {"queued", "running"}:
                    break
                time.sleep(0.2)
            assert job["status"] == "succeeded", job
            assert job["attempts"] == 1
    finally:
        if worker is not None:
            stop_process_group(worker)
        redis.stop()


@needs_servers
@pytest.mark.skipif(not list(Path("/usr/lib/postgresql").glob("*/bin/initdb")),
                    reason="needs PostgreSQL's server binaries for a private cluster")  # fmt: skip
def test_a_small_fault_run_loses_and_duplicates_nothing(tmp_path):
    bench = load_bench()
    plan = bench.fault_plan(kills=2, redis=1, postgres=1)
    report = bench.run(
        jobs=8, uploads=3, plan=plan, every_s=4.0, persistence="none", keep=tmp_path / "run"
    )
    text = "\n".join(report.lines())
    assert sum(report.faults.values()) == len(plan) == 4, text
    assert len(report.jobs.accepted) == 8 and len(report.uploads.accepted) == 3, text
    assert report.audit.lost == [], text
    assert report.audit.duplicated == [], text
    assert report.audit.jobs["succeeded"] + len(report.audit.failures) == 8, text
    assert all(": " in f and not f.endswith(": None") for f in report.audit.failures), text
    assert report.audit.uploads["stored"] == 3, text
    # while the database restarts the API says "try again" (503), never an error of its own
    assert "500" not in report.jobs.answers + report.uploads.answers, text
