"""The coach/scientist story as a plain HTTP client against a running `startlab up`, on both
backends: log in → athlete → upload a synthetic multi-device trial → sync → simulation job
followed over server-sent events to 100 % → comparison table → trajectory download; then the
same for a tracking job fitted to an uploaded, synchronised ergometer sprint."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys

import httpx
import numpy as np
import pandas as pd
import pytest

from backend.ingest.synth import write_synthetic_trial
from tests.conftest import (
    IN_CI,
    REPO,
    TEST_REDIS_URL,
    _create_pg_database,
    _drop_pg_database,
)
from tests.test_up import CRED_LINE, URL_LINE, Up, _env


@pytest.fixture(params=["embedded", "postgres"])
def server(request, tmp_path):  # noqa: ANN001, ANN201
    env_extra: dict[str, str] = {}
    db = None
    if request.param == "postgres":
        try:
            import redis

            redis.Redis.from_url(TEST_REDIS_URL, socket_timeout=2).ping()
            db = _create_pg_database()
        except Exception as exc:
            if IN_CI:
                pytest.fail(f"PostgreSQL + Redis needed in CI: {exc}")
            pytest.skip(f"PostgreSQL/Redis not reachable: {exc}")
        env_extra = {
            "DATABASE_URL": db,
            "REDIS_URL": TEST_REDIS_URL,
            "STARTLAB_ENV": "dev",
            "STARTLAB_QUEUE": f"e2e-{os.getpid()}",
        }
    data = tmp_path / "data"
    env = {**_env(data), **env_extra}
    proc = subprocess.Popen(
        [sys.executable, "-m", "backend.cli", "up", "--port", str(_port())],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    up = Up.__new__(Up)
    up.proc, up.lines = proc, []
    url = up.wait_for(URL_LINE).group(1)
    creds = up.wait_for(CRED_LINE).groups() if request.param == "embedded" else None
    try:
        yield url, creds, env
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=60)
        if db:
            _drop_pg_database(db)


def _port() -> int:
    from tests.test_up import _free_port

    return _free_port()


def _login(url: str, creds, env) -> dict[str, str]:  # noqa: ANN001
    if creds is None:  # external database: no demo seed, so an operator creates the coach
        subprocess.run(
            [
                sys.executable,
                "-m",
                "backend.cli",
                "user",
                "create",
                "--email",
                "coach@team.org",
                "--team",
                "Track",
                "--role",
                "admin",
            ],
            cwd=REPO,
            env={**env, "STARTLAB_PASSWORD": "track-sprint-2026"},
            check=True,
            capture_output=True,
        )
        creds = ("coach@team.org", "track-sprint-2026")
    r = httpx.post(url + "api/auth/login", json={"email": creds[0], "password": creds[1]})
    assert r.status_code == 200, r.text
    return {"Authorization": f"Bearer {r.json()['access_token']}"}


def _follow_to_success(c: httpx.Client, job_id: int) -> None:
    """Follow a job's server-sent events to the end: queued → succeeded, solver iterations
    reported, progress reaching 100 %."""
    events = []
    with c.stream("GET", f"api/jobs/{job_id}/stream", timeout=300) as r:
        for line in r.iter_lines():
            if line.startswith("data: "):
                events.append(json.loads(line[6:]))
    statuses = [e["data"]["status"] for e in events if e["kind"] == "status"]
    assert statuses[0] == "queued" and statuses[-1] == "succeeded", (statuses, events[-3:])
    assert any(e["kind"] == "progress" and e["data"].get("iteration", 0) > 0 for e in events)
    assert [e for e in events if e["kind"] == "progress"][-1]["data"]["percent"] == 100


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_coach_story_over_http(server, tmp_path):
    url, creds, env = server
    h = _login(url, creds, env)
    c = httpx.Client(base_url=url, headers=h, timeout=60)
    assert c.get("api/health").json()["status"] == "ok"

    athlete = c.post(
        "api/athletes",
        json={
            "name": "Cyclist X",
            "sex": "male",
            "height_m": 1.83,
            "mass_kg": 92.0,
            "strength": {"left": {"knee": 0.93}},
        },
    ).json()
    session = c.post("api/sessions", json={"athlete_id": athlete["id"]}).json()
    trial = c.post(
        "api/trials", json={"session_id": session["id"], "kind": "track_standing_start"}
    ).json()
    folder = tmp_path / "trial"
    write_synthetic_trial(folder, seed=21, scenario="track", duration_s=8.0)
    for path in sorted(folder.glob("*.csv")):
        r = c.post(
            f"api/trials/{trial['id']}/recordings", files={"file": (path.name, path.read_bytes())}
        )
        assert r.status_code == 201, (path.name, r.text)
    sync = c.post(f"api/trials/{trial['id']}/sync")
    assert sync.status_code == 200 and not sync.json()["unsynchronised"]

    job = c.post(
        "api/jobs",
        json={
            "kind": "ergometer-predictive",
            "athlete_id": athlete["id"],
            "settings": {
                "duration": 1.0,
                "guess_final_angle": 4.0,
                "solver": {"mesh": 15, "max_meshes": 2},
            },
        },
    ).json()
    _follow_to_success(c, job["id"])

    comp = c.get(f"api/jobs/{job['id']}/comparison", params={"trial_id": trial["id"]}).json()
    assert {"Cadence", "Crank Torque", "Power"} <= {row["label"] for row in comp["table"]}
    traj = pd.read_csv(io.StringIO(c.get(f"api/jobs/{job['id']}/result/trajectory").text))
    assert len(traj) > 10 and {"t", "crank", "crank_torque"} <= set(traj.columns)

    # Data tracking (Sec. 4.2.2) of an instrumented ergometer sprint: crank IMU (angle),
    # power-meter cranks (torque, reed), goniometers (joint angles).
    erg = c.post(
        "api/trials", json={"session_id": session["id"], "kind": "ergometer_seated"}
    ).json()
    folder = tmp_path / "ergometer"
    write_synthetic_trial(
        folder,
        seed=33,
        scenario="ergometer",
        duration_s=5.0,
        devices=("crank_imu", "crank_pm", "goniometer"),
    )
    for path in sorted(folder.glob("*.csv")):
        r = c.post(
            f"api/trials/{erg['id']}/recordings", files={"file": (path.name, path.read_bytes())}
        )
        assert r.status_code == 201, (path.name, r.text)
    sync = c.post(f"api/trials/{erg['id']}/sync")
    assert sync.status_code == 200 and not sync.json()["unsynchronised"], sync.text

    r = c.post(
        "api/jobs",
        json={
            "kind": "ergometer-tracking",
            "athlete_id": athlete["id"],
            "trial_id": erg["id"],
            "settings": {"duration": 1.0, "solver": {"mesh": 15, "max_meshes": 2}},
        },
    )
    assert r.status_code == 202, r.text
    track = r.json()
    measured = track["settings"]["trial"]  # the 1 s window the API cut from the trial
    assert track["settings"]["hip_reference"] == "vertical"
    _follow_to_success(c, track["id"])

    summary = c.get(f"api/jobs/{track['id']}").json()["result"]
    assert summary["success"], summary["status"]
    assert set(summary["R"]) == {"crank", "crank_torque", "hip", "knee", "ankle"}
    # The synthetic rider pedals within the model's reach, except the ankle beyond Table
    # A.1's 0.65 rad dorsiflexion bound: the fit must follow every tracked signal closely.
    assert min(summary["R"][k] for k in ("crank", "crank_torque", "hip", "knee")) > 0.95
    assert summary["R"]["ankle"] > 0.8

    comp = c.get(f"api/jobs/{track['id']}/comparison", params={"trial_id": erg["id"]}).json()
    assert comp["same_crank_angle"]  # a fit of this trial: compared at equal crank angle
    rows = {row["label"]: row for row in comp["table"]}
    assert {"Cadence", "Crank Torque", "Power", "R. Hip", "R. Knee", "R. Ankle"} <= set(rows)
    for label in ("Crank Torque", "Power", "R. Hip", "R. Knee"):
        assert rows[label]["R"] > 0.95, (label, rows[label])
    assert rows["R. Ankle"]["R"] > 0.8, rows["R. Ankle"]
    # cadence is not tracked itself: the tracked angle's rate against the gyro's
    assert rows["Cadence"]["R"] > 0.8, rows["Cadence"]
    for label in ("R. Hip", "R. Knee"):  # at the same crank angle, the same leg pose
        assert rows[label]["unit"] == "deg" and rows[label]["rms"] < 5.7, (label, rows[label])
    # over the whole fitted window (1 s of a rising cadence: > 5 rad of crank angle)
    assert rows["Crank Torque"]["angle_to_rad"] - rows["Crank Torque"]["angle_from_rad"] > 5.0

    traj = pd.read_csv(io.StringIO(c.get(f"api/jobs/{track['id']}/result/trajectory").text))
    assert len(traj) > 10
    assert {"t", "crank", "crank_torque", "joint_angle_knee_r", "hip_r"} <= set(traj.columns)
    # The crank follows the measured one well within the tracking's σ_θ = 0.1 rad.
    err = traj["crank"] - np.interp(traj["t"], measured["t"], measured["crank"])
    assert np.sqrt(np.mean(err**2)) < 0.05, np.sqrt(np.mean(err**2))
