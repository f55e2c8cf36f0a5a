"""Training sessions and trials: create, read, update, delete, scoped to the team."""

from __future__ import annotations


def test_session_and_trial_lifecycle(client, coach, other_coach):
    h = coach.headers
    aid = client.post(
        "/api/athletes",
        headers=h,
        json={"name": "S", "sex": "male", "height_m": 1.8, "mass_kg": 80.0},
    ).json()["id"]
    sid = client.post("/api/sessions", headers=h, json={"athlete_id": aid}).json()["id"]
    r = client.patch(f"/api/sessions/{sid}", headers=h, json={"location": "Lab 2"})
    assert r.status_code == 200 and r.json()["location"] == "Lab 2" and r.json()["notes"] == ""
    assert client.patch(f"/api/sessions/{sid}", headers=h, json={"athlete": 1}).status_code == 422
    tid = client.post(
        "/api/trials", headers=h, json={"session_id": sid, "kind": "ergometer_seated"}
    ).json()["id"]
    r = client.patch(f"/api/trials/{tid}", headers=h, json={"label": "start 3"})
    assert r.json()["label"] == "start 3" and r.json()["athlete_id"] == aid
    too_long = client.patch(f"/api/trials/{tid}", headers=h, json={"label": "x" * 201})
    assert too_long.status_code == 422 and "label" in too_long.json()["detail"]
    for url in (f"/api/sessions/{sid}", f"/api/trials/{tid}"):
        assert client.get(url, headers=other_coach.headers).status_code == 404
        assert client.delete(url, headers=other_coach.headers).status_code == 404
    assert client.delete(f"/api/trials/{tid}", headers=h).status_code == 204
    assert client.get(f"/api/trials/{tid}", headers=h).status_code == 404
    assert client.get(f"/api/sessions/{sid}", headers=h).json()["location"] == "Lab 2"
