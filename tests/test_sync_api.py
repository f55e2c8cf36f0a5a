"""Trial synchronisation over HTTP on a synthetic multi-device trial with known clocks."""

from __future__ import annotations

import io
import json

import numpy as np
import pandas as pd
import pytest

from backend.ingest.synth import write_synthetic_trial
from tests.test_recordings_api import make_trial, upload

DEVICE_OF = {  # synthetic file -> device whose true clock it runs on
    "crank_pm_torque.csv": "crank_pm",
    "crank_pm_reed.csv": "crank_pm",
    "goniometer.csv": "goniometer",
    "frame_imu_Accelerometer.csv": "frame_imu",
}


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):  # noqa: ANN001, ANN201
    out = tmp_path_factory.mktemp("synth")
    truth = json.loads(write_synthetic_trial(out, seed=5, scenario="track").read_text())
    return out, truth


def upload_trial(client, coach, folder) -> tuple[int, dict[str, dict]]:  # noqa: ANN001
    trial_id = make_trial(client, coach)
    recs = {}
    for path in sorted(folder.glob("*.csv")):
        r = upload(client, coach, trial_id, path.name, path.read_bytes())
        assert r.status_code == 201, r.text
        recs[path.name] = r.json()
    return trial_id, recs


def test_sync_recovers_known_clock_offsets_within_one_sample(client, coach, synthetic):
    folder, truth = synthetic
    trial_id, recs = upload_trial(client, coach, folder)
    r = client.post(f"/api/trials/{trial_id}/sync", headers=coach.headers)
    assert r.status_code == 200, r.text
    report = r.json()
    assert report["reference_recording_id"] == recs["crank_imu_Accelerometer.csv"]["id"]
    streams = {s["recording_id"]: s for s in report["streams"]}
    for filename, device in DEVICE_OF.items():
        s = streams[recs[filename]["id"]]
        dev = truth["devices"][device]
        assert abs(s["clock_offset_s"] - dev["offset_s"]) < 1.0 / dev["rate_hz"], filename
        assert s["sync_override"] is False

    # Downloads on the trial clock apply the stored map; the raw stream is unchanged.
    torque = streams[recs["crank_pm_torque.csv"]["id"]]
    dev = client.get(f"/api/streams/{torque['id']}/data", headers=coach.headers)
    tri = client.get(f"/api/streams/{torque['id']}/data?clock=trial", headers=coach.headers)
    t_dev = pd.read_csv(io.StringIO(dev.text))["time_s"].to_numpy()
    t_tri = pd.read_csv(io.StringIO(tri.text))["time_s"].to_numpy()
    assert torque["clock_drift"] is None  # a 12-s trial shows no drift: none is applied
    expected = torque["clock_offset_s"] + t_dev
    assert abs(t_tri - expected).max() < 1e-9


def test_manual_override_survives_a_new_automatic_sync(client, coach, synthetic):
    folder, _ = synthetic
    trial_id, recs = upload_trial(client, coach, folder)
    client.post(f"/api/trials/{trial_id}/sync", headers=coach.headers)
    streams = client.get(f"/api/trials/{trial_id}/sync", headers=coach.headers).json()
    gonio = next(s for s in streams if s["recording_id"] == recs["goniometer.csv"]["id"])
    auto = gonio["clock_offset_s"]
    r = client.put(
        f"/api/streams/{gonio['id']}/sync",
        headers=coach.headers,
        json={"offset_s": auto + 0.25, "note": "aligned by hand on the video"},
    )
    assert r.status_code == 200 and r.json()["sync_override"]
    assert r.json()["columns"]["sync"]["note"] == "aligned by hand on the video"
    client.post(f"/api/trials/{trial_id}/sync", headers=coach.headers)
    again = client.get(f"/api/streams/{gonio['id']}", headers=coach.headers).json()
    assert again["clock_offset_s"] == pytest.approx(auto + 0.25)
    cleared = client.delete(f"/api/streams/{gonio['id']}/sync", headers=coach.headers)
    assert cleared.json()["sync_override"] is False
    client.post(f"/api/trials/{trial_id}/sync", headers=coach.headers)
    back = client.get(f"/api/streams/{gonio['id']}", headers=coach.headers).json()
    assert back["clock_offset_s"] == pytest.approx(auto)


def test_sync_needs_recordings_and_rejects_foreign_ids(client, coach, other_coach, synthetic):
    trial_id = make_trial(client, coach)
    r = client.post(f"/api/trials/{trial_id}/sync", headers=coach.headers)
    assert r.status_code == 422 and "at least two" in r.json()["detail"]
    assert (
        client.post(f"/api/trials/{trial_id}/sync", headers=other_coach.headers).status_code == 404
    )
    folder, _ = synthetic
    trial_id, recs = upload_trial(client, coach, folder)
    r = client.post(
        f"/api/trials/{trial_id}/sync",
        headers=coach.headers,
        json={"reference_recording_id": 10**9},
    )
    assert r.status_code == 422 and "not a time-series recording" in r.json()["detail"]


def test_file_header_facts_are_kept_with_the_recording(client, coach, synthetic):
    folder, truth = synthetic
    trial_id, recs = upload_trial(client, coach, folder)
    reed = recs["crank_pm_reed.csv"]["validation"]["metadata"]
    assert reed["reed_angle_rad"] == pytest.approx(
        np.radians(truth["devices"]["crank_pm"]["reed_angle_deg"])
    )
    assert recs["goniometer.csv"]["validation"]["metadata"]["joint_map"]


@pytest.fixture(scope="module")
def ergometer(tmp_path_factory):  # noqa: ANN001, ANN201
    out = tmp_path_factory.mktemp("ergometer")
    truth = json.loads(
        write_synthetic_trial(out, seed=7, scenario="ergometer", duration_s=8.0).read_text()
    )
    return out, truth


def test_ergometer_trial_syncs_torque_and_mocap_and_refuses_the_stationary_frame(
    client, coach, ergometer
):
    folder, truth = ergometer
    trial_id = make_trial(client, coach, kind="ergometer_seated")
    recs = {}
    for path in sorted([*folder.glob("*.csv"), *folder.glob("*.trc")]):
        r = upload(client, coach, trial_id, path.name, path.read_bytes())
        assert r.status_code == 201, r.text
        recs[path.name] = r.json()
    r = client.post(f"/api/trials/{trial_id}/sync", headers=coach.headers)
    assert r.status_code == 200, r.text
    report = r.json()
    streams = {s["recording_id"]: s for s in report["streams"]}
    # the ergometer torque file (same device as the angle file) and the mocap are timed
    for filename, device in (
        ("ergometer_torque.csv", "ergometer"),
        ("ergometer_angle.csv", "ergometer"),
        ("mocap.trc", "mocap"),
        ("crank_pm_torque.csv", "crank_pm"),
        ("goniometer.csv", "goniometer"),
    ):
        s = streams[recs[filename]["id"]]
        dev = truth["devices"][device]
        assert abs(s["clock_offset_s"] - dev["offset_s"]) < 1.0 / dev["rate_hz"], filename
    # the frame of an ergometer does not move: refused with the reason, no offset
    assert report["unsynchronised"] == ["frame_imu_Accelerometer.csv"]
    reason = report["unsynchronised_reasons"]["frame_imu_Accelerometer.csv"]
    assert "cannot synchronise" in reason and "stationary" in reason
    frame = streams[recs["frame_imu_Accelerometer.csv"]["id"]]
    assert frame["clock_offset_s"] is None and frame["sync_quality"] is None
    assert frame["columns"]["sync"]["unsynchronised"] == reason

    # a manual offset that is cleared again does not survive as a silent automatic one
    client.put(f"/api/streams/{frame['id']}/sync", headers=coach.headers, json={"offset_s": 0.5})
    client.delete(f"/api/streams/{frame['id']}/sync", headers=coach.headers)
    client.post(f"/api/trials/{trial_id}/sync", headers=coach.headers)
    again = client.get(f"/api/streams/{frame['id']}", headers=coach.headers).json()
    assert again["clock_offset_s"] is None and again["sync_override"] is False


def test_a_shared_filename_prefix_is_not_a_shared_clock(client, coach, synthetic):
    """Three devices of one rider and trial, named `<rider>_<trial>_<device>.csv`, were taken
    as one clock (quality 1.0, offset 0, method "reference" for all three). A shared clock
    comes from the content (a `# device:` header, a logger's epoch), never from a name."""
    folder, truth = synthetic
    renamed = {
        "crank_imu_Accelerometer.csv": "rider7_t3_crank.csv",
        "frame_imu_Accelerometer.csv": "rider7_t3_frame.csv",
        "crank_pm_torque.csv": "rider7_t3_power.csv",
    }
    trial_id = make_trial(client, coach)
    ids = {}
    for source, name in renamed.items():
        r = upload(client, coach, trial_id, name, (folder / source).read_bytes())
        assert r.status_code == 201, r.text
        ids[name] = r.json()["id"]
    report = client.post(f"/api/trials/{trial_id}/sync", headers=coach.headers).json()
    assert report["reference_recording_id"] == ids["rider7_t3_crank.csv"]
    streams = {s["recording_id"]: s for s in report["streams"]}
    for name in ("rider7_t3_frame.csv", "rider7_t3_power.csv"):
        s = streams[ids[name]]
        method = (s["columns"].get("sync") or {}).get("method") if s.get("columns") else None
        assert "same clock" not in str(method), (name, method)
        if s["clock_offset_s"] is not None:  # measured: the device's own offset, not 0
            device = {"rider7_t3_frame.csv": "frame_imu", "rider7_t3_power.csv": "crank_pm"}[name]
            dev = truth["devices"][device]
            assert abs(s["clock_offset_s"] - dev["offset_s"]) < 1.0 / dev["rate_hz"], name
            assert s["sync_quality"] is None or s["sync_quality"] < 1.0
        else:
            assert name in report["unsynchronised_reasons"] or any(
                name in k for k in report["unsynchronised_reasons"]
            )
