"""Every file in shared/data/real is read (channels and rate per PROVENANCE.md) or rejected
with an IngestError naming the file and the reason. Expected numbers come from PROVENANCE.md
and, for SRM, the activityio reference decode."""

import math

import numpy as np
import pandas as pd
import pytest

from backend.ingest import IngestError, read_recording

RPM = 2 * math.pi / 60

# file -> (format, {stream: (n_rows, rate_hz or None, required columns)})
READ = {
    "wilkinson-sit-stand/subject01_standing_10_70.trc": (
        "trc",
        {"markers": (1000, 100.0, ["rtoe_x_m", "rcal_y_m", "s2_z_m"])},
    ),
    "wilkinson-sit-stand/subject01_standing_10_70.smr": (
        "smr",
        {
            "crank_angle": (51163, 2000.0, ["crank_angle_rad"]),
            "tangential_force": (
                51163,
                2000.0,
                ["right_tangential_force_N", "left_tangential_force_N"],
            ),
            "radial_force": (51163, 2000.0, ["right_radial_force_N", "left_radial_force_N"]),
            "cadence": (51163, 2000.0, ["cadence_rad_s"]),
            "power": (51163, 2000.0, ["power_W"]),
            "emg": (51162, 2000.0, ["GMax_V", "RF_V", "VL_V", "BF_V", "TA_V", "SOL_V", "GasM_V"]),
        },
    ),
    "wilkinson-rock-no-rock/fu_0000_crank.csv": ("accel_csv", {"accelerometer": (7485, 492, [])}),
    "wilkinson-rock-no-rock/fu_0000_frame.csv": ("accel_csv", {"accelerometer": (7404, 492, [])}),
    "wilkinson-rock-no-rock/fu_0102_crank.csv": ("accel_csv", {"accelerometer": (29658, 492, [])}),
    "wilkinson-rock-no-rock/fu_0102_frame.csv": ("accel_csv", {"accelerometer": (29085, 491, [])}),
    "wilkinson-rock-no-rock/fu_0102_power.csv": (
        "goldencheetah_csv",
        {"record": (45, 1.0, ["power_W", "cadence_rad_s", "left_balance_frac"])},
    ),
    "goldencheetah/2009_12_21_05_42_14.srm": ("srm", {"record": (8664, 1.0, ["power_W"])}),
    "joule/A112008A.srm": ("srm", {"record": (1812, 0.5, ["power_W", "cadence_rad_s"])}),
    "joule/A122309A.srm": ("srm", {"record": (1996, 0.5, ["power_W", "cadence_rad_s"])}),
    "goldencheetah/20130716_202738.fit": ("fit", {"record": (437, 1.0, ["power_W"])}),
    "goldencheetah/Garmin830_with_Stages.fit": (
        "fit",
        {"record": (1798, 1.0, ["power_W", "cadence_rad_s", "right_balance_frac"])},
    ),
    "fitparse/Edge810-Vector-2013-08-16-15-35-10.fit": (
        "fit",
        {"record": (4700, 1.0, ["power_W", "right_balance_frac"])},
    ),
    "fitparse/elemnt-bolt-no-application-id-inside-developer-data-id.fit": (
        "fit",
        {"record": (132, 1.0, ["power_W", "balance_unknown_side_frac"])},
    ),
    "fitparse/garmin-edge-820-bike.fit": ("fit", {"record": (15, None, ["cadence_rad_s"])}),
    "fitparse/sample-activity-indoor-trainer.fit": ("fit", {"record": (2263, 1.0, ["power_W"])}),
    "goldencheetah/activity_769724425.tcx": ("tcx", {"laps": (5, None, ["distance_m"])}),
    "goldencheetah/2013_05_27_08_56_35.json": (
        "goldencheetah_json",
        {"record": (12, 1.0, ["power_W", "cadence_rad_s"])},
    ),
    "goldencheetah/joule-ride.csv": ("joule_csv", {"record": (4439, 1.0, ["torque_Nm"])}),
    "goldencheetah/motoActv_powertap.csv": ("motoactv_csv", {"record": (1541, None, ["power_W"])}),
    "goldencheetah/wattbike_20110430.txt": (
        "wattbike_txt",
        {"record": (3654, 1.0, ["crank_torque_Nm", "power_W"])},
    ),
    "ezc3d-testfiles/Vicon.c3d": (
        "c3d",
        {"markers": (580, 100.0, []), "analog": (11600, 2000.0, [])},
    ),
    "ezc3d-testfiles/FP_Type3.c3d": ("c3d", {"markers": (2, 250.0, []), "analog": (8, 1000.0, [])}),
    "ezc3d-testfiles/Optotrak.c3d": ("c3d", {"markers": (29, 30.0, ["Marker_1_x_m"])}),
    "ezc3d-testfiles/read_NOTworking2.c3d": ("c3d", {"markers": (670, 25.0, ["LFHD_x_m"])}),
}
for _n in ("aero_1_Left", "drops_1_Left", "hoods_1_Left", "hoods_1_Right"):
    READ[f"wilkinson-vantage-com/{_n}.pose"] = (
        "retul_pose",
        {"landmarks": (92, 18.1, ["foot_x_m", "hip_z_m", "wrist_time_s"])},
    )
for _n in (
    "10_53_01",
    "10_57_00",
    "11_01_00",
    "11_04_05",
    "11_06_58",
    "11_09_57",
    "11_13_13",
    "11_16_11",
    "11_19_16",
):
    READ[f"wilkinson-sprint-variance/2020_12_11_{_n}.csv"] = (
        "goldencheetah_csv",
        {"record": (None, 1.0, ["power_W", "left_balance_frac"])},
    )
# MetaWear rates per PROVENANCE.md (n / duration); the median interval may differ by ~1 %
for _dev, rates in (
    ("R02_2018-10-24T18.50.04.541_CEC8F444C813", (12.50, 25.00, 10.10)),
    ("R03_2018-10-24T18.50.04.541_D09BD2CB4836", (12.66, 25.64, 10.00)),
):
    for _sensor, _rate, _col in zip(
        ("Accelerometer", "Gyroscope", "Magnetometer"),
        rates,
        ("accel_x_m_s2", "gyro_z_rad_s", "mag_z_T"),
        strict=True,
    ):
        READ[f"dubief-biofeedback-metawear/{_dev}_{_sensor}.csv"] = (
            "metawear_csv",
            {_sensor.lower(): (None, _rate, [_col])},
        )

# file -> fragment the rejection message must contain
REJECT = {
    "fitparse/activity-settings-corruptheader.fit": "corrupt FIT header",
    "fitparse/activity-unexpected-eof.fit": "truncated",
    "fitparse/coros-pace-2-cycling-misaligned-fields.fit": "invalid field size",
    "goldencheetah/2013-04-11-17-32-50.fit": "jumps backwards",
    "wilkinson-sit-stand/subject01_standing_10_70.S2R": "resource file",
    "fitparse/garmin-edge-820-bike-records.csv": "not recognised",
    "activityio/71d257.csv": "not recognised",
}


def test_every_real_file_is_covered(real_dir):
    files = {
        str(p.relative_to(real_dir))
        for p in real_dir.rglob("*")
        if p.is_file() and p.suffix != ".md"
    }
    assert files == set(READ) | set(REJECT)


@pytest.mark.parametrize("rel", sorted(READ))
def test_real_file_reads(real_dir, rel):
    fmt, streams = READ[rel]
    rec = read_recording(real_dir / rel)
    assert rec.format == fmt
    assert rec.sha256 and len(rec.sha256) == 64
    for name, (n, rate, cols) in streams.items():
        st = rec.stream(name)
        if n is not None:
            assert len(st.data) == n
        if rate is not None:
            assert st.measured_rate_hz == pytest.approx(rate, rel=0.015)
        assert set(cols) <= set(st.channels)
        assert np.all(np.diff(st.time) > 0)


@pytest.mark.parametrize("rel", sorted(REJECT))
def test_real_file_rejected_with_reason(real_dir, rel):
    with pytest.raises(IngestError) as ei:
        read_recording(real_dir / rel)
    err = ei.value
    assert err.file == (real_dir / rel).name
    assert REJECT[rel] in str(err)


def test_bytes_upload_equals_path(real_dir):
    p = real_dir / "fitparse/garmin-edge-820-bike.fit"
    a = read_recording(p)
    b = read_recording(p.read_bytes(), p.name)
    assert a.sha256 == b.sha256
    pd.testing.assert_frame_equal(a.stream("record").data, b.stream("record").data)


def test_srm7_matches_activityio_reference(real_dir):
    ref = pd.read_csv(real_dir / "activityio/71d257.csv", sep="\t")
    rec = read_recording(real_dir / "goldencheetah/2009_12_21_05_42_14.srm")
    d = rec.stream("record").data
    assert len(d) == len(ref) == 8664
    np.testing.assert_array_equal(d["power_W"].to_numpy(), ref["pwr"].to_numpy())
    np.testing.assert_allclose(d["cadence_rad_s"] / RPM, ref["cad"], atol=1e-9)
    np.testing.assert_allclose(d["heart_rate_hz"] * 60, ref["hr"], atol=1e-9)
    np.testing.assert_allclose(d["speed_m_s"] * 3.6, ref["speed"], atol=0.006)  # 2-dp rounding
    np.testing.assert_allclose(d["temperature_C"], ref["temp"], atol=1e-9)
    np.testing.assert_allclose(d["time_s"], ref["time"] - ref["time"].iloc[0], atol=1e-9)
    assert rec.metadata["wheel_circumference_m"] == pytest.approx(2.096)
    assert rec.metadata["zero_offset"] == 567
    assert rec.metadata["slope_Nm_per_Hz"] == pytest.approx(20.5, abs=0.01)


def test_srm6_provenance_facts(real_dir):
    d = read_recording(real_dir / "joule/A112008A.srm").stream("record").data
    assert d["power_W"].max() == 337
    assert d["power_W"].mean() == pytest.approx(205.1, abs=0.05)
    d = read_recording(real_dir / "joule/A122309A.srm")
    assert d.metadata["athlete"] == "AMO"
    assert "2x20 Tempo" in d.metadata["comment"]
    rec = d.stream("record").data
    assert rec["power_W"].max() == 325
    assert rec["cadence_rad_s"].max() / RPM == pytest.approx(113)
    assert rec["speed_m_s"].max() * 3.6 == pytest.approx(36.6, abs=0.05)


def test_fit_matches_fitparse_expected_records(real_dir):
    ref = pd.read_csv(real_dir / "fitparse/garmin-edge-820-bike-records.csv")
    d = read_recording(real_dir / "fitparse/garmin-edge-820-bike.fit").stream("record").data
    assert len(d) == len(ref)
    np.testing.assert_allclose(d["heart_rate_hz"] * 60, ref["heart_rate"])
    np.testing.assert_allclose(d["cadence_rad_s"] / RPM, ref["cadence"])
    np.testing.assert_allclose(d["speed_m_s"], ref["speed"], rtol=1e-3)
    ts = pd.to_datetime(ref["timestamp"].str.replace(" PDT", "", regex=False))
    np.testing.assert_allclose(d["time_s"], (ts - ts.iloc[0]).dt.total_seconds())


def test_fit_lr_balance_decoding(real_dir):
    # Stages (left-only meter): raw 156-191 = right flag 0x80 + 28-63 %
    d = read_recording(real_dir / "goldencheetah/Garmin830_with_Stages.fit").stream("record").data
    b = d["right_balance_frac"].dropna() * 100
    assert b.min() == pytest.approx(28) and b.max() == pytest.approx(63)
    # ELEMNT: raw 6-57 with no right flag -> side unknown
    d = (
        read_recording(
            real_dir / "fitparse/elemnt-bolt-no-application-id-inside-developer-data-id.fit"
        )
        .stream("record")
        .data
    )
    b = d["balance_unknown_side_frac"].dropna() * 100
    assert b.min() == pytest.approx(6) and b.max() == pytest.approx(57)
    d = read_recording(real_dir / "fitparse/Edge810-Vector-2013-08-16-15-35-10.fit")
    assert d.stream("record").data["right_balance_frac"].notna().sum() == 4470


def test_trc_trusts_time_column_over_header(real_dir):
    st = read_recording(real_dir / "wilkinson-sit-stand/subject01_standing_10_70.trc").stream(
        "markers"
    )
    assert st.nominal_rate_hz == 2000
    assert st.measured_rate_hz == pytest.approx(100.0)
    assert st.duration_s == pytest.approx(9.99)
    assert "disagrees" in st.metadata["warning"]
    assert len(st.metadata["labels"]) == 49
    # mm -> m: the feet of a standing cyclist are within ~2 m of the lab origin
    assert np.nanmax(np.abs(st.data.filter(like="_m").to_numpy())) < 3.0


def test_smr_crank_channels_in_si(real_dir):
    rec = read_recording(real_dir / "wilkinson-sit-stand/subject01_standing_10_70.smr")
    ang = rec.stream("crank_angle").data["crank_angle_rad"]
    assert 5.5 < ang.max() - ang.min() < 2 * math.pi + 0.2  # a 0-360 deg channel, in rad
    cad = rec.stream("cadence").data["cadence_rad_s"] / RPM
    assert 20 < cad.median() < 200


def test_gc_csv_missing_balance_code(real_dir):
    rec = read_recording(real_dir / "wilkinson-sprint-variance/2020_12_11_10_53_01.csv")
    st = rec.stream("record")
    raw = pd.read_csv(real_dir / "wilkinson-sprint-variance/2020_12_11_10_53_01.csv")
    assert st.data["left_balance_frac"].isna().sum() == (raw["lrbalance"] == -255).sum()
    assert st.data["left_balance_frac"].max() == pytest.approx(0.69)
    assert "crank_torque_Nm" not in st.channels and "nm" in st.metadata["absent_channels"]
    assert st.data["power_W"].max() == 570


def test_imu_clipping_and_flatline_flags(real_dir):
    st = read_recording(real_dir / "wilkinson-rock-no-rock/fu_0102_frame.csv").stream(
        "accelerometer"
    )
    q = st.metadata["axis_quality"]
    assert max(v["clipped_fraction"] for v in q.values()) > 0  # saturates at 16 g
    assert np.abs(st.data.filter(like="accel").to_numpy()).max() == pytest.approx(156.9, abs=0.1)
    st = read_recording(
        real_dir / "dubief-biofeedback-metawear/R02_2018-10-24T18.50.04.541_"
        "CEC8F444C813_Magnetometer.csv"
    ).stream("magnetometer")
    q = st.metadata["axis_quality"]
    assert q["mag_x_T"]["flat"] and q["mag_y_T"]["flat"] and not q["mag_z_T"]["flat"]
    assert st.data["mag_x_T"].iloc[0] == pytest.approx(-0.002048)


def test_wattbike_clock_and_tcx_laps(real_dir):
    st = read_recording(real_dir / "goldencheetah/wattbike_20110430.txt").stream("record")
    assert st.metadata["clock_format"] == "mm:ss:cc"
    assert st.data["crank_torque_Nm"].max() == pytest.approx(74, abs=0.5)
    rec = read_recording(real_dir / "goldencheetah/activity_769724425.tcx")
    assert rec.metadata["n_laps"] == 5
    assert rec.stream("record").data["power_W"].max() == 429


def test_real_crank_and_frame_imus_sync_consistently(real_dir):
    """rock-no-rock: crank and frame IMUs of one sprint. No ground truth, so check that the
    accelerometer-magnitude offset is antisymmetric and stable across filter cut-offs."""
    from backend.ingest.clocks import sync_by_accel

    c = read_recording(real_dir / "wilkinson-rock-no-rock/fu_0102_crank.csv").stream(
        "accelerometer"
    )
    f = read_recording(real_dir / "wilkinson-rock-no-rock/fu_0102_frame.csv").stream(
        "accelerometer"
    )
    dt = 1 / 492
    a = sync_by_accel(c, f, max_lag_s=10)
    b = sync_by_accel(f, c, max_lag_s=10)
    assert a.quality > 0.3 and b.quality > 0.3
    assert abs(a.offset_s + b.offset_s) < dt
    assert abs(sync_by_accel(c, f, highpass_hz=10.0, max_lag_s=10).offset_s - a.offset_s) < dt


def test_a_wattbike_export_with_an_index_column_is_read_the_same(real_dir, tmp_path):
    """Some Wattbike exports put a row `Index` column first: refused as unrecognised before."""
    source = real_dir / "goldencheetah/wattbike_20110430.txt"
    lines = source.read_text().splitlines()
    indexed = ["Index\t" + lines[0]] + [f"{i}\t{row}" for i, row in enumerate(lines[1:], 1)]
    path = tmp_path / "wattbike_indexed.txt"
    path.write_text("\r\n".join(indexed) + "\r\n")
    plain, with_index = read_recording(source), read_recording(path)
    assert with_index.format == plain.format == "wattbike_txt"
    a, b = plain.stream("record").data, with_index.stream("record").data
    pd.testing.assert_frame_equal(a, b[a.columns])
