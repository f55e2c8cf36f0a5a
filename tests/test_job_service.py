"""Durable jobs: cancel, server-sent progress, and killed workers (job still ends once)."""

from __future__ import annotations

import json
import os
import signal
import time

import psutil
import pytest
from sqlalchemy import func, select

from backend.db.engine import session_scope
from backend.db.models import Result
from tests.conftest import start_worker, stop_process_group
from tests.test_jobs import statuses, wait_terminal

LONG = {"kind": "nlp-demo", "settings": {"size": 1000}}  # ~1500 IPOPT iterations


def wait_running(
    client,
    headers,
    job_id: int,
    min_iteration: int = 5,  # noqa: ANN001
    timeout: float = 60,
) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = client.get(f"/api/jobs/{job_id}", headers=headers).json()
        if job["status"] == "running" and job["progress"].get("iteration", -1) >= min_iteration:
            return job
        assert job["status"] in {"queued", "running"}, job
        time.sleep(0.05)
    raise AssertionError(f"job {job_id} never reported iteration {min_iteration}")


def result_rows(settings, job_id: int) -> int:  # noqa: ANN001
    with session_scope(settings.effective_database_url) as db:
        return db.scalar(select(func.count()).select_from(Result).where(Result.job_id == job_id))


def test_queued_job_cancels_at_once_and_finished_job_cannot(client, coach, deployment):
    from backend.db.models import Job, JobStatus
    from backend.jobs.lifecycle import create as create_job

    with session_scope(deployment.effective_database_url) as db:  # queued, never sent
        job = create_job(db, team_id=coach.team_id, created_by=None, kind="nlp-demo", settings={})
        jid = job.id
    r = client.post(f"/api/jobs/{jid}/cancel", headers=coach.headers)
    assert r.status_code == 200 and r.json()["status"] == "cancelled"
    again = client.post(f"/api/jobs/{jid}/cancel", headers=coach.headers)
    assert again.status_code == 409
    with session_scope(deployment.effective_database_url) as db:
        assert db.get(Job, jid).status is JobStatus.cancelled


def test_running_solve_stops_within_seconds_of_cancel(client, coach, worker):
    jid = client.post("/api/jobs", json=LONG, headers=coach.headers).json()["id"]
    wait_running(client, coach.headers, jid)
    t0 = time.monotonic()
    assert client.post(f"/api/jobs/{jid}/cancel", headers=coach.headers).status_code == 200
    job = wait_terminal(client, coach.headers, jid, timeout=30)
    assert job["status"] == "cancelled" and time.monotonic() - t0 < 5
    assert job["result"] is None
    # The worker is free again: the next job runs.
    ok = client.post("/api/jobs", json={"kind": "nlp-demo"}, headers=coach.headers).json()
    assert wait_terminal(client, coach.headers, ok["id"])["status"] == "succeeded"


def test_progress_streams_as_server_sent_events(client, coach, worker):
    jid = client.post(
        "/api/jobs", json={"kind": "nlp-demo", "settings": {"size": 300}}, headers=coach.headers
    ).json()["id"]
    events = []
    with client.stream("GET", f"/api/jobs/{jid}/stream", headers=coach.headers) as r:
        assert r.status_code == 200
        assert r.headers["content-type"].startswith("text/event-stream")
        block: dict = {}
        for line in r.iter_lines():
            if line.startswith("id: "):
                block["id"] = int(line[4:])
            elif line.startswith("event: "):
                block["event"] = line[7:]
            elif line.startswith("data: "):
                block["data"] = json.loads(line[6:])
            elif line == "" and block:
                events.append(block)
                block = {}
    ids = [e["id"] for e in events]
    assert ids == sorted(ids) and len(set(ids)) == len(ids)
    status_seq = [e["data"]["data"]["status"] for e in events if e["event"] == "status"]
    assert status_seq == ["queued", "running", "succeeded"]
    iters = [e["data"]["data"]["iteration"] for e in events if e["event"] == "progress"]
    assert iters and iters == sorted(iters) and iters[-1] > 0
    # Resuming after an event id replays only what came later.
    with client.stream(
        "GET", f"/api/jobs/{jid}/stream", headers={**coach.headers, "Last-Event-ID": str(ids[-2])}
    ) as r:
        tail = [ln for ln in r.iter_lines() if ln.startswith("id: ")]
    assert tail == [f"id: {ids[-1]}"]


@pytest.fixture
def isolated(deployment):  # noqa: ANN001, ANN201
    """Same database and broker, a queue of its own: only the workers a test starts serve it."""
    import uuid

    from fastapi.testclient import TestClient

    from backend.app import create_app

    settings = deployment.model_copy(update={"queue": f"iso-{uuid.uuid4().hex[:8]}"})
    with TestClient(create_app(settings)) as c:
        yield settings, c


def _pool_children(worker_proc) -> list[psutil.Process]:  # noqa: ANN001
    return psutil.Process(worker_proc.pid).children(recursive=True)


@pytest.mark.timeout(240)
def test_killed_pool_process_job_redelivered_and_succeeds_once(isolated, coach, tmp_path):
    deployment, client = isolated
    proc = start_worker(deployment, tmp_path / "worker.log")
    try:
        jid = client.post("/api/jobs", json=LONG, headers=coach.headers).json()["id"]
        wait_running(client, coach.headers, jid)
        victims = _pool_children(proc)
        assert victims, "prefork pool has no child process"
        for child in victims:  # the process doing the solve dies, as under the OOM killer
            os.kill(child.pid, signal.SIGKILL)
        job = wait_terminal(client, coach.headers, jid, timeout=120)
        assert job["status"] == "succeeded", job
        assert job["attempts"] == 2
        assert statuses(client, coach.headers, jid) == ["queued", "running", "running", "succeeded"]
        assert result_rows(deployment, jid) == 1
    finally:
        stop_process_group(proc)


@pytest.mark.timeout(240)
def test_killed_worker_job_taken_over_by_another_worker_once(isolated, coach, tmp_path):
    deployment, client = isolated
    first = start_worker(deployment, tmp_path / "w1.log")
    second = None
    try:
        jid = client.post("/api/jobs", json=LONG, headers=coach.headers).json()["id"]
        wait_running(client, coach.headers, jid)
        os.killpg(first.pid, signal.SIGKILL)  # the whole worker, main process and pool
        first.wait(10)
        second = start_worker(deployment, tmp_path / "w2.log")
        job = wait_terminal(client, coach.headers, jid, timeout=180)
        assert job["status"] == "succeeded", job
        assert job["attempts"] == 2
        events = client.get(f"/api/jobs/{jid}/events", headers=coach.headers).json()
        assert any(e["kind"] == "lease" and e["data"].get("requeued") for e in events)
        assert result_rows(deployment, jid) == 1
    finally:
        if first.poll() is None:
            stop_process_group(first)
        if second is not None:
            stop_process_group(second)


def test_a_solve_interrupted_by_shutdown_is_left_for_the_next_worker(
    deployment, coach, monkeypatch
):
    """`startlab up` stops the worker's process group: that is the shutdown, not the job. The
    solve's child is stopped and the job stays running (its lease goes stale and the next
    worker takes it), not `failed` with a compiler error as it was."""
    import threading
    import time as _time

    from backend.db.models import Job, JobStatus
    from backend.jobs.lifecycle import create as create_job
    from worker.jobs import runner

    def long_build(raw, progress, out_dir):  # noqa: ANN001, ANN202
        _time.sleep(60)

    monkeypatch.setitem(runner.HANDLERS, "nlp-demo", long_build)
    with session_scope(deployment.effective_database_url) as db:
        jid = create_job(
            db, team_id=coach.team_id, created_by=None, kind="nlp-demo", settings={}
        ).id
    threading.Timer(1.0, runner.STOPPING.set).start()  # what the SIGTERM handler does
    t0 = _time.monotonic()
    try:
        runner.run_job(jid, deployment)
    finally:
        runner.STOPPING.clear()
    assert _time.monotonic() - t0 < 20  # not the 60 s of the build
    with session_scope(deployment.effective_database_url) as db:
        job = db.get(Job, jid)
        assert job.status is JobStatus.running and job.error is None

    # without a shutdown a failing solve fails the job, with its reason
    def boom(raw, progress, out_dir):  # noqa: ANN001, ANN202
        raise RuntimeError("boom")

    monkeypatch.setitem(runner.HANDLERS, "nlp-demo", boom)
    with session_scope(deployment.effective_database_url) as db:
        jid2 = create_job(
            db, team_id=coach.team_id, created_by=None, kind="nlp-demo", settings={}
        ).id
    runner.run_job(jid2, deployment)
    with session_scope(deployment.effective_database_url) as db:
        job = db.get(Job, jid2)
        assert job.status is JobStatus.failed and job.error == "RuntimeError: boom"


def test_a_long_build_renews_the_lease_and_runs_once(deployment, coach, monkeypatch):
    """A build that holds the GIL (CasADi and gcc do) starved the heartbeat thread of its
    process: the reaper called the job orphaned and re-sent it while it ran. The solve now
    runs in a child; the watching process renews the lease throughout."""
    import threading
    import time as _time

    from backend.db.models import Job, JobStatus
    from backend.jobs.lifecycle import create as create_job
    from worker.jobs import runner
    from worker.jobs.lease import orphaned_jobs

    def gil_holding_build(raw, progress, out_dir):  # noqa: ANN001, ANN202
        import sys

        sys.setswitchinterval(30.0)  # this process's threads wait for the loop
        end = _time.monotonic() + 2.5 * deployment.job_stale_after_s
        while _time.monotonic() < end:
            pass
        return {"ok": True}

    monkeypatch.setitem(runner.HANDLERS, "nlp-demo", gil_holding_build)
    with session_scope(deployment.effective_database_url) as db:
        jid = create_job(
            db, team_id=coach.team_id, created_by=None, kind="nlp-demo", settings={}
        ).id
    seen_orphaned, done = [], threading.Event()

    def watch() -> None:
        while not done.wait(0.3):
            with session_scope(deployment.effective_database_url) as db:
                ids = [j.id for j in orphaned_jobs(db, deployment.job_stale_after_s)]
            seen_orphaned.extend(i for i in ids if i == jid)

    watcher = threading.Thread(target=watch)
    watcher.start()
    try:
        runner.run_job(jid, deployment)
    finally:
        done.set()
        watcher.join()
    assert seen_orphaned == []
    with session_scope(deployment.effective_database_url) as db:
        job = db.get(Job, jid)
        assert job.status is JobStatus.succeeded and job.attempts == 1
    assert result_rows(deployment, jid) == 1


def test_the_stop_signal_is_noted_and_passed_on():
    import os
    import signal

    from worker.jobs import runner

    seen = []
    before = signal.signal(signal.SIGTERM, lambda num, frame: seen.append(num))
    try:
        runner.watch_stop_signals()
        os.kill(os.getpid(), signal.SIGTERM)
        assert runner.STOPPING.is_set() and seen == [signal.SIGTERM]
    finally:
        signal.signal(signal.SIGTERM, before)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        runner.STOPPING.clear()


def test_a_team_has_at_most_its_quota_of_active_jobs(coach, deployment):
    """One team cannot fill the queue: past TEAM_MAX_ACTIVE_JOBS queued or running jobs a
    submission is refused (429, nothing stored); another team still submits."""
    from fastapi.testclient import TestClient

    from backend.app import create_app
    from tests.conftest import TeamUser

    small = deployment.model_copy(update={"team_max_active_jobs": 2, "queue": "nobody-listens"})
    with TestClient(create_app(small)) as c:
        body = {"kind": "nlp-demo", "settings": {"size": 2}}
        ids = [c.post("/api/jobs", json=body, headers=coach.headers).json()["id"] for _ in range(2)]
        r = c.post("/api/jobs", json=body, headers=coach.headers)
        assert r.status_code == 429 and "at most 2" in r.json()["detail"]
        other = TeamUser(c, small, "other")
        assert c.post("/api/jobs", json=body, headers=other.headers).status_code == 202
        c.post(f"/api/jobs/{ids[0]}/cancel", headers=coach.headers)  # room again
        assert c.post("/api/jobs", json=body, headers=coach.headers).status_code == 202
