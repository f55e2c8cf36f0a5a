"""The real lab trial through the HTTP API (issue 17): the sit-stand Spike2 ergometer file
and its Qualisys TRC uploaded to one trial, synchronised, and read back as the trial's
signals (Wilkinson et al. 2020, subject 01, standing, 10_70; ../shared/data/real/).

Expected figures come from bench/bench_real_trial.py (2026-12-18) with the margins stated
beside them, and from an estimate made here with plain NumPy on the files themselves: the
pedal spindle by a grid search over the foot, the Spike2 angle at the samples where it
changed, the offset by a grid search on the mean cosine of the angle difference.
"""

from __future__ import annotations

import io
import math

import numpy as np
import pandas as pd
import pytest

from tests.conftest import TeamUser
from tests.test_recordings_api import REAL, make_trial, needs_real, upload

pytestmark = needs_real
FILES = REAL / "wilkinson-sit-stand"
SMR, TRC = "subject01_standing_10_70.smr", "subject01_standing_10_70.trc"

# bench/bench_real_trial.py, 2026-12-18: offset 10.0461 s (2-s windows 10.042-10.051 s, the
# left spindle 10.0464 s), quality 0.99951, the next revolution 2.10x worse
BENCH_OFFSET_S, OFFSET_MARGIN_S = 10.046, 0.005  # 5 ms: ~2 deg of crank at 70 rpm
MIN_QUALITY, MIN_CONTRAST = 0.999, 1.5
# Standing pedalling, broad windows (deg; hip = thigh from the vertical, forward positive;
# knee flexion; ankle dorsiflexion from the foot perpendicular to the shank, Table 3.2):
# a pedalling knee works between ~20-45 deg and ~95-120 deg of flexion, the thigh swings
# from about vertical to 35-60 deg forward, the ankle within about +/-30 deg.
PLAUSIBLE = {
    "hip": ((-15.0, 10.0), (35.0, 60.0)),
    "knee": ((15.0, 45.0), (95.0, 120.0)),
    "ankle": ((-35.0, -5.0), (5.0, 30.0)),
}


@pytest.fixture(scope="module")
def trial(client, deployment):  # noqa: ANN001, ANN201
    coach = TeamUser(client, deployment, "sit-stand")
    trial_id = make_trial(client, coach, kind="ergometer_seated")
    recs = {}
    for name in (SMR, TRC):
        r = upload(client, coach, trial_id, name, (FILES / name).read_bytes())
        assert r.status_code == 201, r.text
        recs[name] = r.json()
    sync = client.post(f"/api/trials/{trial_id}/sync", headers=coach.headers)
    assert sync.status_code == 200, sync.text
    r = client.get(f"/api/trials/{trial_id}/signals", headers=coach.headers)
    assert r.status_code == 200, r.text
    return coach, trial_id, recs, sync.json(), pd.read_csv(io.StringIO(r.text))


def trc_xy(marker: str) -> tuple[np.ndarray, np.ndarray]:
    """Time and (x, y) of a marker straight from the TRC text (mm -> m): x forward, y up."""
    lines = (FILES / TRC).read_text().splitlines()
    names = [n for n in lines[3].split("\t")[2:] if n]
    cols = 2 + 3 * len(names)
    data = np.loadtxt(FILES / TRC, skiprows=5, delimiter="\t", usecols=range(cols))
    i = 2 + 3 * names.index(marker)
    return data[:, 1], data[:, i : i + 2] / 1000.0


def spindle_angle() -> tuple[np.ndarray, np.ndarray]:
    """Right crank angle seen by the mocap (0 = up, forward positive): the point of the
    foot (heel->toe frame, 2.5-mm grid) whose path has the least spread of radius about
    its algebraic circle."""
    t, heel = trc_xy("rcal")
    _, toe = trc_xy("rtoe")
    u = (toe - heel) / np.linalg.norm(toe - heel, axis=1, keepdims=True)
    n = np.column_stack([-u[:, 1], u[:, 0]])
    best = (np.inf, None, None)
    for a in np.arange(0.10, 0.30, 0.0025):
        for b in np.arange(-0.12, 0.0001, 0.0025):
            p = heel + a * u + b * n
            A = np.column_stack([p, np.ones(len(p))])
            sol = np.linalg.lstsq(A, (p**2).sum(axis=1), rcond=None)[0]
            centre = sol[:2] / 2
            spread = np.linalg.norm(p - centre, axis=1).std()
            if spread < best[0]:
                best = (spread, p, centre)
    _, p, c = best
    return t, np.arctan2(p[:, 0] - c[0], p[:, 1] - c[1])


def spike2_angle(client, coach, recs) -> tuple[np.ndarray, np.ndarray]:  # noqa: ANN001
    """The Spike2 angle channel as stored (device clock), at the samples where it changed,
    unwrapped, minus the channel's 180 deg at right TDC."""
    stream = next(s for s in recs[SMR]["streams"] if s["name"] == "crank_angle")
    r = client.get(f"/api/streams/{stream['id']}/data", headers=coach.headers)
    raw = pd.read_csv(io.StringIO(r.text))
    t, a = raw["time_s"].to_numpy(), raw["crank_angle_rad"].to_numpy()
    changed = np.concatenate([[True], np.abs(np.angle(np.exp(1j * np.diff(a)))) > 0.003])
    return t[changed], np.unwrap(a[changed]) - math.pi


def mocap_stream(report: dict) -> dict:
    return next(s for s in report["streams"] if s["name"] == "markers")


def test_the_mocap_clock_is_found_on_the_pedal_spindle(client, trial):  # noqa: ANN001
    coach, _, recs, report, _ = trial
    mocap = mocap_stream(report)
    sync = mocap["columns"]["sync"]
    assert report["unsynchronised"] == []
    assert report["reference_recording_id"] == recs[SMR]["id"]  # the ergometer's clock
    assert sync["method"] == "crank_angle_vs_pedal_spindle"
    assert sync["details"]["lab_axes"] == {"forward": "x", "up": "y"}
    offset = mocap["clock_offset_s"]
    assert offset == pytest.approx(BENCH_OFFSET_S, abs=OFFSET_MARGIN_S)
    assert mocap["sync_quality"] > MIN_QUALITY
    assert sync["details"]["revolution_contrast"] > MIN_CONTRAST
    # the same offset by plain NumPy on the files
    t_m, phi = spindle_angle()
    t_e, theta = spike2_angle(client, coach, recs)
    taus = np.arange(0.0, t_e[-1] - t_m[-1], 0.001)
    score = [np.mean(np.cos(phi - np.interp(t_m + tau, t_e, theta))) for tau in taus]
    assert taus[int(np.argmax(score))] == pytest.approx(offset, abs=OFFSET_MARGIN_S)


def test_the_signals_are_on_one_clock(trial):  # noqa: ANN001
    _, _, _, report, signals = trial
    offset = mocap_stream(report)["clock_offset_s"]
    t_m, phi = spindle_angle()
    theta = np.interp(t_m + offset, signals["t"], signals["crank_angle"])
    resid = np.angle(np.exp(1j * (phi - theta)))
    assert math.degrees(np.sqrt(np.mean(resid**2))) < 3.0  # bench: 1.8 deg
    knees = signals["right_knee"].notna()
    t_knee = signals["t"][knees]
    assert t_knee.iloc[0] == pytest.approx(offset + t_m[0], abs=0.011)
    assert t_knee.iloc[-1] == pytest.approx(offset + t_m[-1], abs=0.011)
    # the right knee extends while the right crank drives (bench: R = 0.84); half a
    # revolution off, it would be flexing
    w = signals.dropna(subset=["right_knee", "right_torque"])
    extension = -np.gradient(w["right_knee"].to_numpy(), w["t"].to_numpy())
    assert np.corrcoef(extension, w["right_torque"])[0, 1] > 0.6


def test_the_torque_scale_against_the_ergometer_power(client, trial):  # noqa: ANN001
    """Only the right crank was recorded (the left channels sit flat at their rail): the
    total crank torque is not measured and the right side delivers half of the PWR
    channel's power if the legs share it equally. Bench, whole revolutions of the mocap
    window: right 82.4 W, PWR 162.8 W, 2 x right / PWR = 1.012."""
    coach, trial_id, _, report, signals = trial
    assert "right_torque" in signals
    assert not {"left_torque", "crank_torque", "power"} & set(signals)
    offset = mocap_stream(report)["clock_offset_s"]
    w = signals[(signals["t"] > offset) & (signals["t"] < offset + 10.0)]
    turns = np.floor((w["crank_angle"] - w["crank_angle"].iloc[0]) / (2 * math.pi))
    w = w[turns < turns.max()]  # whole revolutions
    right = float((w["right_torque"] * w["cadence"]).mean())
    assert 2 * right / float(w["ergometer_power"].mean()) == pytest.approx(1.0, abs=0.05)
    body = {"kind": "ergometer-tracking", "trial_id": trial_id, "settings": {"duration": 2.0}}
    r = client.post("/api/jobs", json=body, headers=coach.headers)
    assert r.status_code == 409
    assert "crank_torque" in r.json()["detail"] and "left tangential" in r.json()["detail"]


def test_joint_angles_of_standing_pedalling(trial):  # noqa: ANN001
    *_, signals = trial
    rpm = signals["cadence"][signals["right_knee"].notna()] * 60 / (2 * math.pi)
    assert rpm.mean() == pytest.approx(70.0, abs=2.0)  # the trial's 70 rpm
    for side in ("right", "left"):
        for joint, ((lo_min, lo_max), (hi_min, hi_max)) in PLAUSIBLE.items():
            v = np.degrees(signals[f"{side}_{joint}"].dropna().to_numpy())
            assert len(v) > 900  # the 10 s of mocap at 100 Hz
            assert lo_min < v.min() < lo_max, (side, joint, v.min())
            assert hi_min < v.max() < hi_max, (side, joint, v.max())
