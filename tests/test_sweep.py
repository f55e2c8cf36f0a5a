"""Sweeps: a grid of settings fanned out as child jobs; the last child writes the table."""

from __future__ import annotations

import pytest

from tests.test_jobs import wait_terminal

GRID = {
    "kind": "nlp-demo",
    "base": {"max_iter": 500},
    "grid": {"size": [2, 40, 80], "x0": [-1.2, 0.5]},
}


def test_sweep_runs_every_grid_point_and_tabulates_them(client, coach, worker):
    r = client.post("/api/jobs", json={"kind": "sweep", "settings": GRID}, headers=coach.headers)
    assert r.status_code == 202, r.text
    assert r.json()["status"] == "running"
    sweep = wait_terminal(client, coach.headers, r.json()["id"], timeout=180)
    assert sweep["status"] == "succeeded", sweep
    children = client.get(f"/api/jobs/{sweep['id']}/children", headers=coach.headers).json()
    assert len(children) == 6 and all(c["status"] == "succeeded" for c in children)
    rows = sweep["result"]["rows"]
    points = {(row["size"], row["x0"]) for row in rows}
    assert points == {(s, x) for s in (2, 40, 80) for x in (-1.2, 0.5)}
    for row in rows:  # each grid point's settings really reached its job
        child = next(c for c in children if c["id"] == row["job_id"])
        assert (child["settings"]["size"], child["settings"]["x0"]) == (row["size"], row["x0"])
        assert row["objective"] == pytest.approx(child["result"]["objective"])
        if row["size"] == 2:  # Rosenbrock's banana has one minimum, f = 0 at (1, 1)
            assert row["objective"] == pytest.approx(0.0, abs=1e-8)
    assert sweep["result"]["succeeded"] == 6


@pytest.mark.parametrize(
    ("settings", "needle"),
    [
        ({"kind": "nlp-demo", "grid": {"sizee": [2, 3]}}, "sizee"),
        ({"kind": "nlp-demo", "grid": {"size": list(range(2, 300))}}, "at most 200"),
        ({"kind": "sweep", "grid": {"size": [2]}}, "settings.kind"),
        ({"kind": "nlp-demo", "grid": {"size": [1]}}, "size"),
        ({"kind": "nlp-demo", "grid": {}}, "at least one"),
    ],
)
def test_bad_sweeps_are_refused_before_anything_runs(client, coach, settings, needle):
    r = client.post(
        "/api/jobs", json={"kind": "sweep", "settings": settings}, headers=coach.headers
    )
    assert r.status_code == 422, r.text
    assert needle in r.json()["detail"]
    assert client.get("/api/jobs", headers=coach.headers).json()["total"] == 0


def test_cancelling_a_sweep_cancels_its_grid_points(client, coach, deployment):
    # No worker consumes this queue: every child is still queued when the sweep is cancelled.
    from fastapi.testclient import TestClient

    from backend.app import create_app

    idle = deployment.model_copy(update={"queue": "nobody-listens-here"})
    with TestClient(create_app(idle)) as c:
        sid = c.post(
            "/api/jobs", json={"kind": "sweep", "settings": GRID}, headers=coach.headers
        ).json()["id"]
        r = c.post(f"/api/jobs/{sid}/cancel", headers=coach.headers)
        assert r.status_code == 200
        children = c.get(f"/api/jobs/{sid}/children", headers=coach.headers).json()
        assert {ch["status"] for ch in children} == {"cancelled"}
        assert c.get(f"/api/jobs/{sid}", headers=coach.headers).json()["status"] == "cancelled"
