"""Done-when checks on synthetic trials: every expected number comes from the synth
ground truth (truth.json / truth.parquet), never from the code under test."""

import json
import math

import numpy as np
import pandas as pd
import pytest

from backend.ingest import read_recording
from backend.ingest.clocks import (
    TrialClocks,
    cadence_from_events,
    sync_by_accel,
    sync_by_signal,
    sync_gates_to_onset,
    sync_mocap_to_crank,
)
from backend.ingest.crank_angle import crank_angle_from_gyro
from backend.ingest.frame_motion import frame_motion
from backend.ingest.goniometer import calibrate_session
from backend.ingest.joint_angles import sagittal_angles
from backend.ingest.synth import write_synthetic_trial

SEEDS = (11, 12)


class Trial:
    def __init__(self, path):
        self.dir = path.parent
        self.truth = json.loads(path.read_text())
        self.sig = pd.read_parquet(self.dir / "truth.parquet")

    def read(self, name):
        return read_recording(self.dir / name)

    def dev(self, name):
        return self.truth["devices"][name]

    def true(self, col, t):
        return np.interp(t, self.sig["time_s"], self.sig[col])


@pytest.fixture(scope="module", params=SEEDS)
def track(request, tmp_path_factory):
    return Trial(
        write_synthetic_trial(
            tmp_path_factory.mktemp(f"track{request.param}"), seed=request.param, duration_s=14.0
        )
    )


@pytest.fixture(scope="module")
def ergo(tmp_path_factory):
    return Trial(
        write_synthetic_trial(
            tmp_path_factory.mktemp("ergo"), seed=5, duration_s=12.0, scenario="ergometer"
        )
    )


def _ref(trial):
    return trial.read("crank_imu_Accelerometer.csv").stream("accelerometer")


@pytest.mark.parametrize(
    "device,file,stream",
    [
        ("crank_pm", "crank_pm_torque.csv", "torque"),
        ("goniometer", "goniometer.csv", "goniometer"),
        ("frame_imu", "frame_imu_Accelerometer.csv", "accelerometer"),
    ],
)
def test_accel_offsets_within_one_sample(track, device, file, stream):
    m = sync_by_accel(_ref(track), track.read(file).stream(stream))
    truth = track.dev(device)
    assert abs(m.offset_s - truth["offset_s"]) < 1.0 / truth["rate_hz"]
    assert m.quality > 0.2


def test_drift_recovered_on_long_trial(tmp_path):
    tr = Trial(
        write_synthetic_trial(tmp_path, seed=3, duration_s=150.0, devices=("crank_imu", "crank_pm"))
    )
    m = sync_by_accel(_ref(tr), tr.read("crank_pm_torque.csv").stream("torque"))
    truth = tr.dev("crank_pm")
    assert m.details["drift_significant"]
    assert m.drift == pytest.approx(truth["drift"], abs=10e-6)
    t_end = 140.0
    assert abs(m.to_trial(t_end) - (truth["offset_s"] + (1 + truth["drift"]) * t_end)) < 1 / 80


def test_crank_angle_within_2deg_after_reed(track):
    gyr = track.read("crank_imu_Gyroscope.csv").stream("gyroscope")
    reed = track.read("crank_pm_reed.csv")
    m = sync_by_accel(_ref(track), track.read("crank_pm_torque.csv").stream("torque"))
    ca = crank_angle_from_gyro(
        gyr.time,
        gyr.data["gyro_z_rad_s"].to_numpy(),
        m.to_trial(reed.stream("reed").time),
        reed.metadata["reed_angle_rad"],
    )
    moving = ca.t > track.truth["release_s"]
    err = ca.angle_rad - track.true("crank_angle_rad", ca.t)
    assert math.degrees(np.sqrt(np.mean(err[moving] ** 2))) < 2.0
    # without reed correction the gyro scale error makes it drift far beyond that
    raw = np.concatenate(
        [[0], np.cumsum(np.diff(gyr.time) * gyr.data["gyro_z_rad_s"].to_numpy()[1:])]
    )
    raw_err = raw + track.true("crank_angle_rad", ca.t[0]) - track.true("crank_angle_rad", ca.t)
    assert math.degrees(np.abs(raw_err[moving]).max()) > 10


def test_gates_and_frame_position(track):
    gyr = track.read("crank_imu_Gyroscope.csv").stream("gyroscope")
    gates = track.read("timing.csv").stream("gates").data
    tg = sync_gates_to_onset(gates["time_s"].iloc[0], gyr.time, gyr.data["gyro_z_rad_s"].to_numpy())
    assert abs(tg.offset_s - track.dev("timing")["offset_s"]) < 0.01  # one IMU sample
    fr = track.read("frame_imu_Accelerometer.csv").stream("accelerometer")
    m = sync_by_accel(_ref(track), fr)
    fm = frame_motion(
        m.to_trial(fr.time),
        fr.data["accel_x_m_s2"].to_numpy(),
        float(tg.to_trial(gates["time_s"].iloc[0])),
        tg.to_trial(gates["time_s"].to_numpy()),
        gates["distance_m"].to_numpy(),
    )
    t15 = track.dev("timing")["gates"]["15m"]
    assert abs(np.interp(t15, fm.t, fm.position_m) - 15.0) < 0.2
    assert len(fm.residual_before_m) == len(gates)
    assert np.abs(fm.residual_after_m).max() <= np.abs(fm.residual_before_m).max() + 1e-9
    err = fm.position_m - track.true("position_m", fm.t)
    assert np.sqrt(np.mean(err**2)) < 0.2


def test_frame_position_with_only_the_15m_gate(track):
    """The thesis case: only gate release and the 15 m stamp fall inside the trial."""
    gyr = track.read("crank_imu_Gyroscope.csv").stream("gyroscope")
    gates = track.read("timing.csv").stream("gates").data.iloc[:2]
    assert gates["event"].tolist() == ["gate_release", "15m"]
    tg = sync_gates_to_onset(gates["time_s"].iloc[0], gyr.time, gyr.data["gyro_z_rad_s"].to_numpy())
    fr = track.read("frame_imu_Accelerometer.csv").stream("accelerometer")
    m = sync_by_accel(_ref(track), fr)
    t_rel = float(tg.to_trial(gates["time_s"].iloc[0]))
    fm = frame_motion(
        m.to_trial(fr.time),
        fr.data["accel_x_m_s2"].to_numpy(),
        t_rel,
        tg.to_trial(gates["time_s"].to_numpy()),
        gates["distance_m"].to_numpy(),
    )
    assert fm.correction == "bias fit to one gate"
    t15 = track.dev("timing")["gates"]["15m"]
    assert abs(np.interp(t15, fm.t, fm.position_m) - 15.0) < 0.2
    upto = fm.t <= t15
    err = fm.position_m[upto] - track.true("position_m", fm.t[upto])
    assert np.sqrt(np.mean(err**2)) < 0.1
    v_err = np.interp(t15, fm.t, fm.velocity_m_s) - track.true("velocity_m_s", t15)
    assert abs(v_err) < 0.3


def test_goniometer_within_1deg(track):
    g = track.read("goniometer.csv")
    cal = calibrate_session(
        track.read("goniometer_calibration.csv"), track.read("goniometer_neutral.csv"), g
    )
    assert cal.joint_map == track.dev("goniometer")["joint_map"]
    gains = np.degrees([cal.gain_rad_per_volt[f"gonio_{i + 1}"] for i in range(8)])
    np.testing.assert_allclose(gains, track.dev("goniometer")["gain_deg_per_V"], rtol=0.01)
    m = sync_by_accel(_ref(track), g.stream("goniometer"))
    ang = cal.angles(g.stream("goniometer"))
    t = m.to_trial(ang["time_s"].to_numpy())
    for joint in cal.joint_map.values():
        e = np.degrees(ang[f"{joint}_rad"].to_numpy() - track.true(f"{joint}_rad", t))
        assert np.sqrt(np.mean(e**2)) < 1.0, joint
        assert np.percentile(np.abs(e), 95) < 1.0, joint


def test_mocap_to_ergometer_and_joint_angles(ergo):
    ang_ev = ergo.read("ergometer_angle.csv").stream("crank_events")
    markers = ergo.read("mocap.trc").stream("markers")
    toe = markers.data[["RTOE_x_m", "RTOE_y_m"]].to_numpy()
    m = sync_mocap_to_crank(
        markers.time, toe, ang_ev.time, ang_ev.data["crank_angle_rad"].to_numpy()
    )
    # truth: mocap -> trial and ergometer -> trial; mocap -> ergometer = difference
    mo, er = ergo.dev("mocap"), ergo.dev("ergometer")
    expected = (mo["offset_s"] - er["offset_s"]) / (1 + er["drift"])
    assert abs(m.offset_s - expected) < 1 / mo["rate_hz"]
    assert m.quality > 0.99
    ja = sagittal_angles(
        markers.data, hip="RHIP", knee="RKNE", ankle="RANK", heel="RHEE", toe="RTOE"
    )
    t = mo["offset_s"] + (1 + mo["drift"]) * ja["time_s"].to_numpy()
    for j in ("hip", "knee", "ankle"):
        e = np.degrees(ja[f"{j}_rad"].to_numpy() - ergo.true(f"right_{j}_rad", t))
        assert np.sqrt(np.mean(e**2)) < 0.5, j


def test_ergometer_to_crank_imu_by_cadence(ergo):
    ev = ergo.read("ergometer_angle.csv").stream("crank_events")
    tc, wc = cadence_from_events(ev.time, ev.data["crank_angle_rad"].to_numpy())
    gyr = ergo.read("crank_imu_Gyroscope.csv").stream("gyroscope")
    m = sync_by_signal(gyr.time, gyr.data["gyro_z_rad_s"].to_numpy(), tc, wc, highpass_hz=1.0)
    assert abs(m.offset_s - ergo.dev("ergometer")["offset_s"]) < 1 / 200


def test_session_sync_override_keeps_automatic_estimate(track):
    s = TrialClocks("crank_imu")
    s.clocks["crank_pm"] = sync_by_accel(
        _ref(track), track.read("crank_pm_torque.csv").stream("torque")
    )
    auto = s.clocks["crank_pm"].offset_s
    s.override("crank_pm", -1.0, note="checked by eye")
    assert s.clocks["crank_pm"].manual and s.to_trial("crank_pm", 2.0) == pytest.approx(1.0)
    assert s.clocks["crank_pm"].details["automatic"]["offset_s"] == auto
    s2 = TrialClocks.from_dict(json.loads(json.dumps(s.to_dict())))
    assert s2.to_trial("crank_pm", 2.0) == pytest.approx(1.0)
    assert s2.to_trial("crank_imu", 2.0) == 2.0


def test_ergometer_high_frequency_cadence_and_power(ergo):
    from backend.ingest.ergometer import ergometer_power

    tq = ergo.read("ergometer_torque.csv").stream("torque")
    ev = ergo.read("ergometer_angle.csv").stream("crank_events")
    out = ergometer_power(tq, ev)
    er = ergo.dev("ergometer")
    t = er["offset_s"] + (1 + er["drift"]) * out["time_s"].to_numpy()
    moving = (t > ergo.truth["release_s"] + 0.5) & (out["time_s"] < ev.time[-1])
    w_true = ergo.true("cadence_rad_s", t)
    assert np.abs(out["cadence_rad_s"].to_numpy() - w_true)[moving].max() < 0.05 * w_true.max()
    th_err = out["crank_angle_rad"].to_numpy() - ergo.true("crank_angle_rad", t)
    assert np.degrees(np.abs(th_err[moving])).max() < 0.5  # exact at every 5 deg event
    p_true = (ergo.true("left_torque_Nm", t) + ergo.true("right_torque_Nm", t)) * w_true
    p = out["power_W"].to_numpy()
    assert abs(p[moving].mean() - p_true[moving].mean()) < 0.02 * p_true[moving].mean()


def test_synchronise_session_track(track):
    from backend.ingest.synchronise import on_trial_clock, synchronise_recordings

    files = {
        "crank_imu_acc": "crank_imu_Accelerometer.csv",
        "crank_imu_gyro": "crank_imu_Gyroscope.csv",
        "crank_pm": "crank_pm_torque.csv",
        "reed": "crank_pm_reed.csv",
        "frame_imu": "frame_imu_Accelerometer.csv",
        "goniometer": "goniometer.csv",
        "timing": "timing.csv",
    }
    recs = {k: track.read(f) for k, f in files.items()}
    raw = recs["crank_pm"].stream("torque").data.copy()
    sync = synchronise_recordings(
        recs,
        "crank_imu_acc",
        crank_gyro="crank_imu_gyro",
        same_clock={"crank_imu_gyro": "crank_imu_acc", "reed": "crank_pm"},
    )
    assert set(sync.clocks) == set(files)
    for key, dev in (
        ("crank_pm", "crank_pm"),
        ("goniometer", "goniometer"),
        ("frame_imu", "frame_imu"),
        ("reed", "crank_pm"),
    ):
        assert (
            abs(sync.clocks[key].offset_s - track.dev(dev)["offset_s"])
            < 1 / track.dev(dev)["rate_hz"]
        )
    assert abs(sync.clocks["timing"].offset_s - track.dev("timing")["offset_s"]) < 0.01
    derived = on_trial_clock(recs["crank_pm"].stream("torque"), sync, "crank_pm")
    pd.testing.assert_frame_equal(recs["crank_pm"].stream("torque").data, raw)  # untouched
    assert derived["trial_time_s"].iloc[0] == pytest.approx(
        track.dev("crank_pm")["offset_s"] + raw["time_s"].iloc[0], abs=0.0125
    )
