"""Every API route that names an object answers another team exactly as if the object did
not exist, whatever the method: 404, or the refusal that comes first for any id (403 on an
admins-only route, 422 for a missing body), never a success (issue 18: nothing of a team's may
leak to, or be changed by, another)."""

from __future__ import annotations

import re

from backend.ingest.synth import write_synthetic_trial
from tests.test_recordings_api import make_trial, upload

MISSING = {"name": "no-such-file.json"}


def _objects(client, coach, tmp_path) -> dict[str, object]:  # noqa: ANN001
    """One existing object of `coach`'s team per path parameter of the API."""
    trial_id = make_trial(client, coach)
    trial = client.get(f"/api/trials/{trial_id}", headers=coach.headers).json()
    write_synthetic_trial(tmp_path, seed=3, scenario="track", duration_s=4.0)
    path = next(tmp_path.glob("*Accelerometer*.csv"))
    rec = upload(client, coach, trial_id, path.name, path.read_bytes())
    assert rec.status_code == 201, rec.text
    stream_id = client.get(f"/api/trials/{trial_id}/streams", headers=coach.headers).json()[0]["id"]
    job = client.post("/api/jobs", headers=coach.headers, json={"kind": "nlp-demo", "settings": {}})
    assert job.status_code == 202, job.text
    token = client.post("/api/tokens", headers=coach.headers, json={"name": "script"})
    me = client.get("/api/me", headers=coach.headers).json()
    return {
        "athlete_id": trial["athlete_id"],
        "session_id": trial["session_id"],
        "trial_id": trial_id,
        "recording_id": rec.json()["id"],
        "stream_id": stream_id,
        "job_id": job.json()["id"],
        "token_id": token.json()["id"],
        "user_id": me["id"],
        "name": "metadata.json",
    }


def test_every_route_naming_an_object_is_404_to_another_team(client, coach, other_coach, tmp_path):
    ids = _objects(client, coach, tmp_path)
    checked = []
    for path, operations in client.app.openapi()["paths"].items():
        params = re.findall(r"\{([^}]+)\}", path)
        if not params:
            continue
        url = path.format(**{p: ids[p] for p in params})
        missing = path.format(**{p: MISSING.get(p, 2**31 - 1) for p in params})
        for method in (m.upper() for m in operations):
            r = client.request(method, url, json={}, headers=other_coach.headers)
            assert r.status_code >= 400, f"{method} {url} -> {r.status_code}: {r.text}"
            ghost = client.request(method, missing, json={}, headers=other_coach.headers)
            assert r.status_code == ghost.status_code, f"{method} {path}: existence shows"
            checked.append(r.status_code)
    assert len(checked) >= 30 and checked.count(404) >= 25
    # and nothing changed for the owner
    for name in ("athlete", "session", "trial", "recording", "stream", "job"):
        plural = {"athlete": "athletes", "session": "sessions", "trial": "trials"}.get(name)
        url = f"/api/{plural or name + 's'}/{ids[name + '_id']}"
        assert client.get(url, headers=coach.headers).status_code == 200, url
