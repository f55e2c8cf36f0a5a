"""Pins the angle and clock conventions (Table 3.2, Sec. 4.1) with hand-built geometry."""

import json
import math

import numpy as np
import pandas as pd
import pytest

from backend.ingest import read_recording
from backend.ingest.clocks import ClockMap, sync_mocap_to_crank
from backend.ingest.joint_angles import sagittal_angles
from backend.ingest.synth import write_synthetic_trial


def posture(hip, knee, ankle, heel, toe):
    cols = {"time_s": [0.0]}
    for name, p in zip(("H", "K", "A", "E", "T"), (hip, knee, ankle, heel, toe), strict=True):
        cols[f"{name}_x_m"], cols[f"{name}_y_m"], cols[f"{name}_z_m"] = [p[0]], [p[1]], [0.0]
    a = sagittal_angles(pd.DataFrame(cols), hip="H", knee="K", ankle="A", heel="E", toe="T")
    return [math.degrees(a[c].iloc[0]) for c in ("hip_rad", "knee_rad", "ankle_rad")]


def test_neutral_standing_is_zero():
    # legs straight, foot flat and perpendicular to the shank (x forward, y up)
    assert posture((0, 1), (0, 0.5), (0, 0.1), (-0.05, 0), (0.15, 0)) == pytest.approx([0, 0, 0])


def test_flexion_and_dorsiflexion_positive():
    # thigh forward horizontal (hip flexion 90), shank vertical (knee flexion 90)
    h, k, a = posture((0, 1), (0.5, 1), (0.5, 0.5), (0.45, 0.4), (0.65, 0.4))
    assert (h, k, a) == pytest.approx((90, 90, 0))
    # toes raised 20 deg toward the shin: dorsiflexion is positive
    up = (math.cos(math.radians(20)), math.sin(math.radians(20)))
    _, _, a = posture((0, 1), (0, 0.5), (0, 0.1), (0, 0), (0.2 * up[0], 0.2 * up[1]))
    assert a == pytest.approx(20)
    # toes pointed down 30 deg: plantar flexion negative
    dn = (math.cos(math.radians(30)), -math.sin(math.radians(30)))
    _, _, a = posture((0, 1), (0, 0.5), (0, 0.1), (0, 0), (0.2 * dn[0], 0.2 * dn[1]))
    assert a == pytest.approx(-30)
    # hip extension (knee behind the hip) is negative
    h, _, _ = posture((0, 1), (-0.2, 0.55), (-0.2, 0.1), (-0.25, 0), (-0.05, 0))
    assert h < 0


def test_lab_axes_can_be_flipped():
    cols = {"time_s": [0.0]}
    for n, p in zip(
        "HKAET", ((0, 1), (-0.5, 1), (-0.5, 0.5), (-0.45, 0.4), (-0.65, 0.4)), strict=True
    ):
        cols[f"{n}_x_m"], cols[f"{n}_y_m"], cols[f"{n}_z_m"] = [p[0]], [p[1]], [0.0]
    a = sagittal_angles(
        pd.DataFrame(cols), hip="H", knee="K", ankle="A", heel="E", toe="T", forward="-x"
    )
    assert math.degrees(a["hip_rad"].iloc[0]) == pytest.approx(90)


def test_clock_map_composition():
    inner = ClockMap(2.0, 1e-4, 0.9, "a")  # device -> intermediate
    outer = ClockMap(-1.0, -5e-5, 0.8, "b")  # intermediate -> trial
    both = inner.then(outer)
    t = np.array([0.0, 10.0, 100.0])
    np.testing.assert_allclose(both.to_trial(t), outer.to_trial(inner.to_trial(t)))
    np.testing.assert_allclose(both.to_device(both.to_trial(t)), t)
    assert both.quality == 0.8


def test_synth_frame_imu_clipping_is_flagged(tmp_path):
    p = write_synthetic_trial(tmp_path, seed=8, duration_s=20.0, devices=("frame_imu",))
    truth = json.loads(p.read_text())["devices"]["frame_imu"]
    st = read_recording(tmp_path / "frame_imu_Accelerometer.csv").stream("accelerometer")
    q = st.metadata["axis_quality"]["accel_z_m_s2"]
    assert q["full_scale"] == pytest.approx(16 * 9.80665)
    assert q["clipped_fraction"] * len(st.data) == pytest.approx(truth["clipped_samples"], abs=2)


def test_real_sit_stand_mocap_to_crank_angle(real_dir):
    """The one real trial with both mocap and crank angle: right-foot markers agree."""
    mk = read_recording(real_dir / "wilkinson-sit-stand/subject01_standing_10_70.trc").stream(
        "markers"
    )
    ang = read_recording(real_dir / "wilkinson-sit-stand/subject01_standing_10_70.smr").stream(
        "crank_angle"
    )
    res = {}
    for m in ("rtoe", "rmt5"):
        xyz = mk.data[[f"{m}_{a}_m" for a in "xyz"]].to_numpy()
        res[m] = sync_mocap_to_crank(mk.time, xyz, ang.time, ang.data["crank_angle_rad"].to_numpy())
        assert res[m].quality > 0.98
        assert 0.15 < res[m].details["crank_radius_m"] < 0.19  # a real crank length
        # the 10 s TRC must sit inside the 25.6 s ergometer recording
        assert ang.time[0] <= res[m].offset_s <= ang.time[-1] - 9.99
    assert abs(res["rtoe"].offset_s - res["rmt5"].offset_s) < 0.01  # one mocap sample
