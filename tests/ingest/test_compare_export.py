"""Compare (eq. 4.1, 5 deg bins, asymmetry, per-revolution tables) and export round trips."""

import json
import math

import numpy as np
import pandas as pd
import pytest

from backend.ingest import read_recording
from backend.ingest.correlation import (
    asymmetry_index,
    compare_on_crank_angle,
    crank_bin_stats,
    pearson_r,
    range_of_motion,
    resample_on_crank_angle,
    revolution_table,
)
from backend.ingest.export import export_table, markers_from_stream, write_mot, write_trc
from backend.ingest.synth import write_synthetic_trial


def test_pearson_r_eq_4_1():
    a = np.array([1.0, 2.0, 3.0, 4.0, 6.0])
    assert pearson_r(a, 2 * a + 1) == pytest.approx(1.0)
    assert pearson_r(a, -a) == pytest.approx(-1.0)
    b = np.array([2.0, 1.0, 4.0, 3.0, 5.0])
    # hand computation: mean a=3.2, b=3; sum((a-3.2)(b-3)) = 10; sd_a^2=3.7, sd_b^2=2.5
    assert pearson_r(a, b) == pytest.approx(10 / 4 / math.sqrt(3.7 * 2.5))
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=200), rng.normal(size=200)
    assert pearson_r(x, x + y) == pytest.approx(np.corrcoef(x, x + y)[0, 1])


def test_resample_on_crank_angle_recovers_angle_function():
    t = np.linspace(0, 5, 2001)
    theta = 0.4 * t**2 + 0.3 * np.sin(3 * t) * t  # nonuniform, increasing rotation
    theta = np.maximum.accumulate(theta)
    values = np.sin(theta) + 0.1 * theta
    ts = t[::7]
    grid, v = resample_on_crank_angle(ts, values[::7], t, theta)
    assert grid[1] - grid[0] == pytest.approx(math.radians(1))
    ok = np.isfinite(v)
    np.testing.assert_allclose(v[ok], np.sin(grid[ok]) + 0.1 * grid[ok], atol=2e-3)


def test_compare_r_across_different_pedalling_rates():
    # same angle profile at two cadences: R on crank angle is 1, on time it would not be
    t1, t2 = np.linspace(0, 4, 800), np.linspace(0, 6, 1200)
    th1, th2 = 3.0 * t1**1.2, 2.0 * t2**1.1
    r = compare_on_crank_angle((t1, np.cos(th1), t1, th1), (t2, np.cos(th2), t2, th2))
    assert r["R"] == pytest.approx(1.0, abs=1e-4)
    assert r["rms"] < 1e-3


def test_crank_bin_stats_mean_and_sd_across_trials():
    angle = np.linspace(0, 4 * math.pi, 4000, endpoint=False)
    trials = [(angle, np.sin(angle) + k) for k in (0.0, 1.0, 2.0)]
    s = crank_bin_stats(trials)
    assert len(s) == 144  # 720 deg / 5 deg
    assert (s["n_trials"] == 3).all()
    np.testing.assert_allclose(s["sd"], 1.0, atol=1e-12)  # sd of (0, 1, 2)
    centre = s["bin_centre_rad"].to_numpy()
    np.testing.assert_allclose(s["mean"], np.sin(centre) + 1.0, atol=2e-3)
    w = crank_bin_stats(trials, wrap=True)
    assert len(w) == 72 and w["bin_start_rad"].max() == pytest.approx(math.radians(355))


def test_asymmetry_and_revolutions_against_synth_truth(tmp_path):
    p = write_synthetic_trial(tmp_path, seed=4, duration_s=10.0, devices=("crank_imu", "crank_pm"))
    truth = json.loads(p.read_text())
    sig = pd.read_parquet(tmp_path / "truth.parquet")
    pm = read_recording(tmp_path / "crank_pm_torque.csv").stream("torque")
    dev = truth["devices"]["crank_pm"]
    tt = dev["offset_s"] + (1 + dev["drift"]) * pm.time
    theta = np.interp(tt, sig["time_s"], sig["crank_angle_rad"])
    left, right = pm.data["left_torque_Nm"].to_numpy(), pm.data["right_torque_Nm"].to_numpy()
    tab = revolution_table(tt, theta, left + right, left, right)
    assert len(tab) >= 10
    # cadence per revolution = 2*pi / the true revolution duration
    th_true = sig["crank_angle_rad"].to_numpy()
    for _, row in tab.iloc[2:].iterrows():
        k = round(np.interp(row["start_s"], sig["time_s"], th_true) / (2 * math.pi))
        t_a, t_b = np.interp([2 * math.pi * k, 2 * math.pi * (k + 1)], th_true, sig["time_s"])
        assert row["cadence_rad_s"] == pytest.approx(2 * math.pi / (t_b - t_a), rel=0.01)
    late = tab.iloc[3:]
    ratio = truth["right_over_left_torque"]
    expected = (ratio - 1) / ((ratio + 1) / 2)
    assert late["peak_torque_asymmetry"].median() == pytest.approx(expected, abs=0.02)
    # mean power = mean torque * cadence; compare with the truth's torque*omega average
    r = tab.iloc[5]
    sel = (sig["time_s"] >= r["start_s"]) & (sig["time_s"] < r["end_s"])
    p_true = ((sig["left_torque_Nm"] + sig["right_torque_Nm"]) * sig["cadence_rad_s"])[sel].mean()
    assert r["mean_power_W"] == pytest.approx(p_true, rel=0.03)


def test_range_of_motion_asymmetry():
    th = np.linspace(0, 6 * math.pi, 3000)
    right = np.radians(40 + 25 * np.sin(th))  # ROM 50 deg
    left = np.radians(40 + 22.5 * np.sin(th + math.pi))  # ROM 45 deg
    left[10] = np.nan  # a dropped sample does not break ROM
    assert math.degrees(range_of_motion(right)) == pytest.approx(50, abs=0.01)
    assert math.degrees(range_of_motion(left)) == pytest.approx(45, abs=0.01)
    idx = asymmetry_index(range_of_motion(right), range_of_motion(left))
    assert idx == pytest.approx(5 / 47.5, abs=1e-3)


def test_export_csv_parquet_mot_trc_round_trip(tmp_path):
    write_synthetic_trial(
        tmp_path, seed=6, duration_s=6.0, scenario="ergometer", devices=("mocap",)
    )
    st = read_recording(tmp_path / "mocap.trc").stream("markers")
    export_table(st, tmp_path / "m.csv")
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "m.csv"), st.data, check_exact=False)
    export_table(st, tmp_path / "m.parquet")
    back = pd.read_parquet(tmp_path / "m.parquet")
    pd.testing.assert_frame_equal(back, st.data)
    import pyarrow.parquet as pq

    meta = json.loads(pq.read_schema(tmp_path / "m.parquet").metadata[b"startlab"])
    assert meta["measured_rate_hz"] == pytest.approx(st.measured_rate_hz)
    mk = markers_from_stream(st)
    write_trc(tmp_path / "out.trc", st.time, mk)
    again = read_recording(tmp_path / "out.trc").stream("markers")
    assert again.nominal_rate_hz == pytest.approx(150, rel=1e-3)
    assert "warning" not in again.metadata
    for m, xyz in mk.items():
        np.testing.assert_allclose(
            again.data[[f"{m}_{a}_m" for a in "xyz"]].to_numpy(), xyz, atol=1e-8
        )
    t = np.linspace(0, 1, 11)
    write_mot(tmp_path / "a.mot", t, {"knee_angle_r": np.full(11, math.pi / 2)})
    lines = (tmp_path / "a.mot").read_text().splitlines()
    assert lines[:6] == [
        "joint_angles",
        "version=1",
        "nRows=11",
        "nColumns=2",
        "inDegrees=yes",
        "endheader",
    ]
    mot = pd.read_csv(tmp_path / "a.mot", sep="\t", skiprows=6)
    assert list(mot.columns) == ["time", "knee_angle_r"]
    np.testing.assert_allclose(mot["knee_angle_r"], 90.0)
    with pytest.raises(ValueError):
        export_table(st, tmp_path / "m.xlsx")


def test_display_units_convert_once_at_the_edge():
    from backend.ingest.export import display_units

    df = pd.DataFrame(
        {
            "time_s": [1.0],
            "cadence_rad_s": [2 * math.pi],
            "knee_rad": [math.pi / 2],
            "speed_m_s": [10.0],
            "heart_rate_hz": [2.0],
            "grid_hz": [3.0],
            "event": ["15m"],
        }
    )
    out = display_units(df)
    assert list(out.columns) == [
        "time_s",
        "cadence_rpm",
        "knee_deg",
        "speed_km_h",
        "heart_rate_bpm",
        "grid_hz",
        "event",
    ]
    assert out.iloc[0].tolist() == pytest.approx([1.0, 60.0, 90.0, 36.0, 120.0, 3.0, "15m"])
