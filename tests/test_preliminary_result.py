"""A running simulation's first-mesh answer through the API and the dashboard (issue 16, item
3): marked preliminary while the job refines, replaced by the final answer."""

from __future__ import annotations

import io

import pandas as pd
import pytest

from backend.db.engine import session_scope
from backend.db.models import Job, JobStatus
from backend.storage import result_dir
from tests.test_jobs import wait_terminal
from tests.test_simulation_jobs import SMALL
from worker.problems import run_problem


def _running_job(settings, team_id: int) -> int:
    """A job row as a worker holds it (not queued: no worker of the session may take it)."""
    with session_scope(settings.effective_database_url) as db:
        job = Job(team_id=team_id, kind="ergometer-predictive", status=JobStatus.running)
        db.add(job)
        db.flush()
        return job.id


def test_the_api_serves_the_first_mesh_while_the_job_refines(client, coach, deployment, app):
    from fastapi.testclient import TestClient

    browser = TestClient(app)  # its own cookie jar: the dashboard's session
    r = browser.post("/login", data={"email": coach.email, "password": coach.password})
    assert r.status_code in (200, 303), r.text
    job_id = _running_job(deployment, coach.team_id)
    url = f"/api/jobs/{job_id}/result"
    assert client.get(url, headers=coach.headers).status_code == 404
    seen = {}

    def progress(event):
        if event.get("stage") != "preliminary":
            return
        r = client.get(url, headers=coach.headers)
        seen["result"] = r.json() if r.status_code == 200 else r.text
        traj = client.get(f"{url}/trajectory?format=csv", headers=coach.headers)
        ok = traj.status_code == 200
        seen["trajectory"] = pd.read_csv(io.StringIO(traj.text)) if ok else None
        seen["page"] = browser.get(f"/results/{job_id}").text
        seen["job_page"] = browser.get(f"/jobs/{job_id}").text

    out = result_dir(deployment.files_dir, coach.team_id, job_id)
    final = run_problem("ergometer-predictive", SMALL, progress, out)
    body = seen["result"]
    assert isinstance(body, dict), body
    assert body["preliminary"] is True and body["summary"]["preliminary"] is True
    assert body["summary"]["mesh"] == {"ride": 15}
    assert "trajectory_ride.parquet" in body["files"] and body["phases"] == ["ride"]
    assert len(seen["trajectory"]) == 2 * 15 + 1  # Hermite-Simpson points of the first mesh
    assert 'id="preliminary-notice"' in seen["page"]  # the dashboard says what it shows
    assert "Open the preliminary answer" in seen["job_page"]
    assert 'id="preliminary" hidden' not in seen["job_page"]
    assert final["mesh"] == {"ride": 30}
    assert not (out / "preliminary").exists()  # the final answer replaced it


@pytest.mark.slow
def test_a_job_announces_its_preliminary_answer_then_succeeds(client, coach, worker):
    r = client.post(
        "/api/jobs", headers=coach.headers, json={"kind": "ergometer-predictive", "settings": SMALL}
    )
    job = wait_terminal(client, coach.headers, r.json()["id"], timeout=300)
    assert job["status"] == "succeeded", job["error"]
    events = client.get(f"/api/jobs/{job['id']}/events", headers=coach.headers).json()
    stages = [e["data"].get("stage") for e in events if e["kind"] == "progress"]
    assert "preliminary" in stages
    assert stages.index("preliminary") < len(stages) - 1  # more work followed it
    result = client.get(f"/api/jobs/{job['id']}/result", headers=coach.headers).json()
    assert result["preliminary"] is False and "preliminary" not in result["summary"]
    assert "robustness" in result["summary"]
