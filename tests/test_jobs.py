"""The job round trip over a real broker and a real Celery worker, on both backends."""

from __future__ import annotations

import time

import pytest


def wait_terminal(client, headers, job_id: int, timeout: float = 60) -> dict:  # noqa: ANN001
    deadline = time.monotonic() + timeout
    seen = []
    while time.monotonic() < deadline:
        job = client.get(f"/api/jobs/{job_id}", headers=headers).json()
        if not seen or seen[-1] != job["status"]:
            seen.append(job["status"])
        if job["status"] in {"succeeded", "failed", "cancelled"}:
            job["_seen"] = seen
            return job
        time.sleep(0.05)
    raise AssertionError(f"job {job_id} still {seen[-1]} after {timeout} s")


def statuses(client, headers, job_id: int) -> list[str]:  # noqa: ANN001
    events = client.get(f"/api/jobs/{job_id}/events", headers=headers).json()
    return [e["data"]["status"] for e in events if e["kind"] == "status"]


def test_nlp_job_goes_queued_running_succeeded(client, coach, worker):
    r = client.post("/api/jobs", json={"kind": "nlp-demo"}, headers=coach.headers)
    assert r.status_code == 202, r.text
    assert r.json()["status"] == "queued"
    job = wait_terminal(client, coach.headers, r.json()["id"])
    assert job["status"] == "succeeded", job
    # Rosenbrock's minimum is (1, 1) with f = 0.
    assert job["result"]["x"] == pytest.approx([1.0, 1.0], abs=1e-6)
    assert job["result"]["objective"] == pytest.approx(0.0, abs=1e-10)
    assert statuses(client, coach.headers, job["id"]) == ["queued", "running", "succeeded"]
    assert job["attempts"] == 1 and job["started_at"] and job["finished_at"]


def test_failing_job_ends_failed_with_the_solver_reason(client, coach, worker):
    r = client.post(
        "/api/jobs", json={"kind": "nlp-demo", "settings": {"max_iter": 2}}, headers=coach.headers
    )
    job = wait_terminal(client, coach.headers, r.json()["id"])
    assert job["status"] == "failed"
    assert "Maximum_Iterations_Exceeded" in job["error"]
    assert job["result"] is None
    assert statuses(client, coach.headers, job["id"]) == ["queued", "running", "failed"]


def test_bad_submissions_are_rejected_before_queueing(client, coach):
    r = client.post("/api/jobs", json={"kind": "no-such-kind"}, headers=coach.headers)
    assert r.status_code == 422 and "nlp-demo" in r.json()["detail"]
    r = client.post(
        "/api/jobs", json={"kind": "nlp-demo", "settings": {"max_iter": 0}}, headers=coach.headers
    )
    assert r.status_code == 422 and "settings.max_iter" in r.json()["detail"]
    r = client.post(
        "/api/jobs", json={"kind": "nlp-demo", "settings": {"tolerance": 1}}, headers=coach.headers
    )
    assert r.status_code == 422
    r = client.post(
        "/api/jobs", json={"kind": "nlp-demo", "athlete_id": 999999}, headers=coach.headers
    )
    assert r.status_code == 404
    assert client.get("/api/jobs", headers=coach.headers).json()["total"] == 0


def test_idempotency_key_returns_the_same_job(client, coach, worker):
    body = {"kind": "nlp-demo", "idempotency_key": "sweep-42"}
    first = client.post("/api/jobs", json=body, headers=coach.headers)
    again = client.post("/api/jobs", json=body, headers=coach.headers)
    assert first.status_code == 202 and again.status_code == 200
    assert first.json()["id"] == again.json()["id"]
    assert client.get("/api/jobs", headers=coach.headers).json()["total"] == 1


def test_jobs_are_team_scoped(client, coach, other_coach, worker):
    job_id = client.post("/api/jobs", json={"kind": "nlp-demo"}, headers=coach.headers).json()["id"]
    assert client.get(f"/api/jobs/{job_id}", headers=other_coach.headers).status_code == 404
    assert client.get(f"/api/jobs/{job_id}/events", headers=other_coach.headers).status_code == 404
    assert client.get("/api/jobs", headers=other_coach.headers).json()["total"] == 0
    wait_terminal(client, coach.headers, job_id)


def test_list_filters_by_status(client, coach, worker):
    ok = client.post("/api/jobs", json={"kind": "nlp-demo"}, headers=coach.headers).json()["id"]
    bad = client.post(
        "/api/jobs", json={"kind": "nlp-demo", "settings": {"max_iter": 1}}, headers=coach.headers
    ).json()["id"]
    wait_terminal(client, coach.headers, ok)
    wait_terminal(client, coach.headers, bad)
    failed = client.get("/api/jobs?status=failed", headers=coach.headers).json()
    assert [j["id"] for j in failed["items"]] == [bad]


def test_broker_down_fails_the_job_instead_of_leaving_it_queued(coach, deployment, tmp_path):
    from fastapi.testclient import TestClient

    from backend.app import create_app
    from tests.conftest import make_settings

    if deployment.database_url:
        broken = make_settings(
            DATABASE_URL=deployment.database_url,
            STARTLAB_ENV="dev",
            REDIS_URL="redis://127.0.0.1:1/0",
            DATA_DIR=str(tmp_path),
        )
    else:  # embedded: same SQLite, a socket nobody listens on
        broken = make_settings(
            DATABASE_URL=deployment.effective_database_url,
            REDIS_URL=f"redis+socket://{tmp_path}/none.sock",
            STARTLAB_ENV="dev",
            DATA_DIR=str(tmp_path),
        )
    app = create_app(broken)
    app.state.celery.conf.broker_connection_retry = False
    app.state.celery.conf.broker_connection_max_retries = 0
    app.state.celery.conf.broker_transport_options = {"max_retries": 0}
    with TestClient(app) as c:
        r = c.post("/api/jobs", json={"kind": "nlp-demo"}, headers=coach.headers)
        assert r.status_code == 503
        jobs = c.get("/api/jobs", headers=coach.headers).json()["items"]
        assert jobs[0]["status"] == "failed" and "broker unavailable" in jobs[0]["error"]
        assert c.get("/api/health").status_code == 503
