"""Sessions, trials and recording uploads over HTTP: real device files, bad input, scoping."""

from __future__ import annotations

import hashlib
import io

import pandas as pd
import pytest

from tests.conftest import SHARED

REAL = SHARED / "data" / "real"
needs_real = pytest.mark.skipif(not REAL.is_dir(), reason=f"shared data not found at {REAL}")
ATHLETE = {"name": "Cyclist X", "sex": "male", "height_m": 1.83, "mass_kg": 92.0}


def make_trial(client, coach, kind: str = "track_standing_start") -> int:  # noqa: ANN001
    aid = client.post("/api/athletes", json=ATHLETE, headers=coach.headers).json()["id"]
    r = client.post(
        "/api/sessions", json={"athlete_id": aid, "location": "Milton"}, headers=coach.headers
    )
    assert r.status_code == 201, r.text
    r = client.post(
        "/api/trials",
        json={"session_id": r.json()["id"], "kind": kind, "label": "start 3"},
        headers=coach.headers,
    )
    assert r.status_code == 201, r.text
    assert r.json()["athlete_id"] == aid
    return r.json()["id"]


def upload(client, coach, trial_id: int, name: str, data: bytes, **form):  # noqa: ANN001, ANN201
    return client.post(
        f"/api/trials/{trial_id}/recordings",
        headers=coach.headers,
        files={"file": (name, data, "application/octet-stream")},
        data=form,
    )


def stored_files(settings) -> set[str]:  # noqa: ANN001
    root = settings.files_dir
    return {str(p.relative_to(root)) for p in root.rglob("*") if p.is_file()}


def test_sessions_and_trials_are_team_scoped(client, coach, other_coach):
    trial_id = make_trial(client, coach)
    trial = client.get(f"/api/trials/{trial_id}", headers=coach.headers).json()
    assert client.get(f"/api/trials/{trial_id}", headers=other_coach.headers).status_code == 404
    sid = trial["session_id"]
    assert client.get(f"/api/sessions/{sid}", headers=other_coach.headers).status_code == 404
    # Another team cannot hang a trial on this session, nor a session on this athlete.
    r = client.post(
        "/api/trials",
        json={"session_id": sid, "kind": "ergometer_seated"},
        headers=other_coach.headers,
    )
    assert r.status_code == 404
    r = client.post(
        "/api/sessions", json={"athlete_id": trial["athlete_id"]}, headers=other_coach.headers
    )
    assert r.status_code == 404
    listed = client.get(f"/api/trials?session_id={sid}", headers=coach.headers).json()
    assert [t["id"] for t in listed["items"]] == [trial_id]
    assert client.get("/api/trials", headers=other_coach.headers).json()["total"] == 0
    bad = client.post("/api/trials", json={"session_id": sid, "kind": "bmx"}, headers=coach.headers)
    assert bad.status_code == 422 and "kind" in bad.json()["detail"]


@needs_real
def test_upload_real_fit_file_keeps_raw_and_exposes_streams(client, coach, other_coach):
    trial_id = make_trial(client, coach)
    raw = (REAL / "fitparse" / "garmin-edge-820-bike.fit").read_bytes()
    r = upload(client, coach, trial_id, "garmin-edge-820-bike.fit", raw)
    assert r.status_code == 201, r.text
    rec = r.json()
    assert rec["sha256"] == hashlib.sha256(raw).hexdigest() and rec["size_bytes"] == len(raw)
    assert rec["validation"]["format"] and rec["streams"]
    assert client.get(f"/api/recordings/{rec['id']}/raw", headers=coach.headers).content == raw
    assert (
        client.get(f"/api/recordings/{rec['id']}", headers=other_coach.headers).status_code == 404
    )
    stream = rec["streams"][0]
    csv = client.get(f"/api/streams/{stream['id']}/data?format=csv", headers=coach.headers)
    frame = pd.read_csv(io.StringIO(csv.text))
    assert "time_s" in frame and len(frame) == stream["n_samples"]
    assert frame["time_s"].is_monotonic_increasing
    pq = client.get(f"/api/streams/{stream['id']}/data?format=parquet", headers=coach.headers)
    assert len(pd.read_parquet(io.BytesIO(pq.content))) == stream["n_samples"]
    not_synced = client.get(f"/api/streams/{stream['id']}/data?clock=trial", headers=coach.headers)
    assert not_synced.status_code == 409 and "sync" in not_synced.json()["detail"]
    listed = client.get(f"/api/trials/{trial_id}/streams", headers=coach.headers).json()
    assert {s["id"] for s in listed} == {s["id"] for s in rec["streams"]}

    dup = upload(client, coach, trial_id, "renamed.fit", raw)
    assert dup.status_code == 409 and dup.json()["existing_recording_id"] == rec["id"]

    assert client.delete(f"/api/recordings/{rec['id']}", headers=coach.headers).status_code == 204
    assert client.get(f"/api/trials/{trial_id}/recordings", headers=coach.headers).json() == []


@needs_real
@pytest.mark.parametrize(
    "path",
    [
        "fitparse/activity-unexpected-eof.fit",
        "fitparse/activity-settings-corruptheader.fit",
        "fitparse/PROVENANCE.md",
    ],
)
def test_bad_files_are_422_naming_the_file_and_nothing_is_stored(client, coach, deployment, path):
    trial_id = make_trial(client, coach)
    before = stored_files(deployment)
    name = path.rsplit("/", 1)[1]
    r = upload(client, coach, trial_id, name, (REAL / path).read_bytes())
    assert r.status_code == 422, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    assert name in r.json()["detail"]
    assert client.get(f"/api/trials/{trial_id}/recordings", headers=coach.headers).json() == []
    assert stored_files(deployment) == before


def test_wrong_columns_name_the_column(client, coach):
    trial_id = make_trial(client, coach)
    body = b"# startlab-schema: ergometer/1\ntime_s,torque\n0.0,1\n0.005,2\n"
    r = upload(client, coach, trial_id, "erg.csv", body)
    assert r.status_code == 422
    assert "erg.csv" in r.json()["detail"]


def test_empty_and_oversize_uploads(client, coach, deployment, monkeypatch):
    trial_id = make_trial(client, coach)
    r = upload(client, coach, trial_id, "empty.csv", b"")
    assert r.status_code == 422 and "empty" in r.json()["detail"]
    monkeypatch.setattr(deployment, "upload_max_bytes", 1000)
    before = stored_files(deployment)
    r = upload(client, coach, trial_id, "big.csv", b"x" * 5000)
    assert r.status_code == 413 and "big.csv" in r.json()["detail"]
    assert stored_files(deployment) == before


def test_upload_needs_a_trial_of_your_team(client, coach, other_coach):
    trial_id = make_trial(client, coach)
    r = upload(client, other_coach, trial_id, "x.csv", b"time_s\n0\n")
    assert r.status_code == 404


@needs_real
def test_mocap_stream_exports_as_trc_and_non_angle_stream_refuses_mot(client, coach):
    trial_id = make_trial(client, coach, kind="ergometer_standing")
    raw = (REAL / "wilkinson-sit-stand" / "subject01_standing_10_70.trc").read_bytes()
    r = upload(client, coach, trial_id, "subject01_standing_10_70.trc", raw)
    assert r.status_code == 201, r.text
    stream = r.json()["streams"][0]
    trc = client.get(f"/api/streams/{stream['id']}/data?format=trc", headers=coach.headers)
    assert trc.status_code == 200
    header = trc.text.splitlines()
    assert header[0].startswith("PathFileType") and "mm" in header[2]
    assert int(header[2].split("\t")[2]) == stream["n_samples"]  # NumFrames
    mot = client.get(f"/api/streams/{stream['id']}/data?format=mot", headers=coach.headers)
    assert mot.status_code == 422 and "angle" in mot.json()["detail"]


def test_a_file_shared_by_two_trials_is_kept_once_and_each_trial_has_it(client, coach, deployment):
    """A goniometer calibration file is recorded once per session and belongs to every trial
    of it: the same bytes are a duplicate within a trial only. The raw file is stored once
    and removed with the last recording that references it."""
    from backend.ingest.synth import write_synthetic_trial

    folder = deployment.data_dir / "shared-cal"
    write_synthetic_trial(folder, seed=5, scenario="ergometer", duration_s=4.0)
    raw = (folder / "goniometer_calibration.csv").read_bytes()
    first, second = make_trial(client, coach), make_trial(client, coach)
    a = upload(client, coach, first, "goniometer_calibration.csv", raw)
    b = upload(client, coach, second, "goniometer_calibration.csv", raw)
    assert a.status_code == 201 and b.status_code == 201, b.text
    again = upload(client, coach, second, "copy.csv", raw)
    assert again.status_code == 409 and "this trial" in again.json()["detail"]
    before = stored_files(deployment)
    assert (
        client.delete(f"/api/recordings/{a.json()['id']}", headers=coach.headers).status_code == 204
    )
    kept = client.get(f"/api/recordings/{b.json()['id']}/raw", headers=coach.headers)
    assert kept.status_code == 200 and kept.content == raw
    assert (
        client.delete(f"/api/recordings/{b.json()['id']}", headers=coach.headers).status_code == 204
    )
    assert len(stored_files(deployment)) < len(before)  # the raw file went with the last one


def test_merged_duplicate_timestamps_are_reported_with_the_upload(client, coach):
    """A TCX (or FIT) record repeated at a lap was merged without a word; the upload's
    validation report now says how many and why."""
    source = REAL / "goldencheetah/activity_769724425.tcx"
    text = source.read_text()
    start = text.index("<Trackpoint>")
    end = text.index("</Trackpoint>", start) + len("</Trackpoint>")
    repeated = text[:end] + text[start:end] + text[start:end] + text[end:]  # twice more
    trial_id = make_trial(client, coach)

    def merged(name: str, data: bytes) -> int:
        r = upload(client, coach, trial_id, name, data)
        assert r.status_code == 201, r.text
        said = [w for w in r.json()["validation"]["warnings"] if "repeated" in w]
        return int(said[0].split()[1]) if said else 0

    in_the_file = merged("ride.tcx", source.read_bytes())  # the export repeats some itself
    assert merged("ride_with_lap.tcx", repeated.encode()) == in_the_file + 2
