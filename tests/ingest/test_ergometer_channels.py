"""An ergometer logged through a Spike2 ADC, and motion capture timed on it: held values,
crank angle and its zero, pedal torques, the pedal spindle, lab axes, the clock offset.

Synthetic records with a known truth, and the conventions pinned on the real sit-stand file."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from backend.ingest import read_recording
from backend.ingest.clocks import NotSynchronisable, pedal_spindle, sync_mocap_to_crank
from backend.ingest.ergometer import (
    SPIKE2_ANGLE_AT_RIGHT_TDC_RAD,
    crank_from_angle_channel,
    dead_force_channel,
    held_updates,
    pedal_torques,
)
from backend.ingest.joint_angles import lab_axes

ADC_HZ, DEVICE_HZ = 2000.0, 100.0
SIT_STAND = "wilkinson-sit-stand/subject01_standing_10_70"


def true_angle(t: np.ndarray) -> np.ndarray:
    """~70 rpm with a 2-per-revolution speed ripple and a slow rise (rad, 0 = right TDC)."""
    w = 7.3
    return 0.4 + w * t + 0.02 * t**2 + 0.03 * np.sin(2 * w * t)


def held_record(seed: int = 1, late_every: int = 23, drop_every: int = 31):
    """A 10-s 100 Hz ergometer angle channel (0.5-deg resolution, reading pi at right TDC)
    held to 2 kHz with ADC noise; every `late_every`-th update carries the angle of 30 ms
    before, every `drop_every`-th update is missing (the previous value held)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 10.0, 1 / ADC_HZ)
    k = np.arange(int(10.0 * DEVICE_HZ))
    tk = k / DEVICE_HZ
    measured_at = tk - np.where(k % late_every == 5, 0.03, 0.0)
    value = np.round(true_angle(measured_at) / math.radians(0.5)) * math.radians(0.5)
    dropped = k % drop_every == 7
    for i in np.flatnonzero(dropped):
        value[i] = value[i - 1]
    held = value[np.searchsorted(tk, t, "right") - 1]
    channel = np.mod(held + SPIKE2_ANGLE_AT_RIGHT_TDC_RAD, 2 * math.pi)
    return t, channel + rng.normal(0, 3e-4, len(t)), tk, dropped


def test_held_updates_recover_the_device_samples():
    t, channel, tk, dropped = held_record()
    force = np.interp(t, tk, 300 * np.sin(tk))[np.searchsorted(tk, t, "right") - 1]
    upd = held_updates(t, {"angle": channel, "force": force}, wrapped={"angle"})
    assert upd.period_s == pytest.approx(1 / DEVICE_HZ)
    kept = tk[~dropped]
    assert len(upd.t) == len(kept) and upd.n_repeated == dropped.sum()
    np.testing.assert_allclose(upd.t, kept, atol=0.6 / ADC_HZ)


def test_a_sampled_record_is_returned_as_it_is():
    t = np.arange(0.0, 2.0, 1 / ADC_HZ)
    x = np.sin(7 * t) + np.random.default_rng(2).normal(0, 1e-3, len(t))
    upd = held_updates(t, {"x": x})
    assert upd.period_s is None and len(upd.t) == len(t)


def test_crank_angle_and_cadence_from_a_held_late_and_dropping_channel():
    t, channel, _, _ = held_record()
    crank = crank_from_angle_channel(t, channel)
    truth = true_angle(crank.t)
    err = crank.angle_rad - truth
    assert math.degrees(np.sqrt(np.mean(err**2))) < 0.3
    cadence = 7.3 + 0.04 * crank.t + 0.06 * 7.3 * np.cos(2 * 7.3 * crank.t)
    inner = (crank.t > 0.2) & (crank.t < 9.8)
    rpm_err = (crank.cadence_rad_s - cadence)[inner] * 60 / (2 * math.pi)
    assert np.abs(rpm_err).max() < 1.5  # no spikes at the late and missing updates
    assert crank.n_late >= 0.8 * len(np.arange(1000)[np.arange(1000) % 23 == 5])
    # the zero: the channel reads pi at right TDC -> StartLab's 0, first angle in [0, 2 pi)
    assert 0.0 <= crank.angle_rad[0] < 2 * math.pi
    assert crank.angle_rad[0] == pytest.approx(0.4, abs=math.radians(1.0))


def test_a_dead_force_channel_is_not_measured():
    t = np.arange(0.0, 5.0, 1 / ADC_HZ)
    rng = np.random.default_rng(3)
    frame = {
        "time_s": t,
        "right_tangential_force_N": 200 + 250 * np.sin(7.3 * t) + rng.normal(0, 0.5, len(t)),
        "left_tangential_force_N": -2849.0 + np.round(rng.normal(0, 0.2, len(t)) / 0.174) * 0.174,
    }
    pt = pedal_torques(pd.DataFrame(frame), crank_length_m=0.17)
    assert set(pt.torque_nm) == {"right"} and "left" in pt.not_measured
    assert "no measurement" in pt.not_measured["left"]
    right = np.interp(pt.t, t, frame["right_tangential_force_N"])
    np.testing.assert_allclose(pt.torque_nm["right"], 0.17 * right, atol=0.17 * 2.0)


def foot_on_pedal(theta: np.ndarray, seed: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Heel and toe (forward, up) of a shoe clipped to a 0.17 m crank about (0.3, 0.25), the
    spindle 0.2 m along and 0.07 m below the heel-toe line, the foot pitching with the crank."""
    rng = np.random.default_rng(seed)
    spindle = np.array([0.3, 0.25]) + 0.17 * np.column_stack([np.sin(theta), np.cos(theta)])
    pitch = -0.1 + 0.25 * np.sin(theta + 0.5)
    along = np.column_stack([np.cos(pitch), np.sin(pitch)])
    normal = np.column_stack([-along[:, 1], along[:, 0]])
    heel = spindle - 0.2 * along + 0.07 * normal
    toe = heel + 0.3 * along
    noise = lambda: rng.normal(0, 3e-4, heel.shape)  # noqa: E731
    return heel + noise(), toe + noise()


def test_pedal_spindle_is_found_in_the_foot():
    theta = true_angle(np.arange(0.0, 5.0, 0.01))
    heel, toe = foot_on_pedal(theta)
    sp = pedal_spindle(heel, toe)
    assert sp.radius_m == pytest.approx(0.17, abs=1e-3)
    np.testing.assert_allclose(sp.centre, [0.3, 0.25], atol=1e-3)
    np.testing.assert_allclose(sp.in_foot_m, [0.2, -0.07], atol=2e-3)
    phi = np.arctan2(sp.xy[:, 0] - sp.centre[0], sp.xy[:, 1] - sp.centre[1])
    resid = np.angle(np.exp(1j * (phi - theta)))
    assert math.degrees(np.sqrt(np.mean(resid**2))) < 0.5  # the crank angle itself
    # the heel marker alone is far off the crank angle, by an amount that varies
    h = heel - heel.mean(axis=0)
    phi_heel = np.unwrap(np.arctan2(h[:, 0], h[:, 1]))
    assert np.std(np.angle(np.exp(1j * (phi_heel - theta)))) > math.radians(5)


def test_lab_axes_from_the_markers():
    """A lab whose x is up and whose forward is -z (the bicycle across y)."""
    theta = true_angle(np.arange(0.0, 4.0, 0.01))
    heel, toe = foot_on_pedal(theta)
    hip = np.column_stack([np.full(len(theta), 0.1), np.full(len(theta), 1.0)])

    def lab(p: np.ndarray) -> np.ndarray:  # (forward, up) -> lab (x, y, z)
        return np.column_stack([p[:, 1], np.full(len(p), 0.2), -p[:, 0]])

    assert lab_axes(lab(hip), lab(toe)) == ("-z", "x")


def spindle_and_crank(t_mocap: np.ndarray, lag: float, cadence_drift: float):
    """A right pedal spindle at the mocap frames and an ergometer crank angle on its own
    clock, mocap frame t seen at ergometer time t + lag."""
    t_erg = np.arange(0.0, 25.0, 0.01)
    theta = 1.0 + 7.3 * t_erg + cadence_drift * np.sin(0.4 * t_erg)
    th_at = np.interp(t_mocap + lag, t_erg, theta)
    xy = np.array([0.3, 0.25]) + 0.176 * np.column_stack([np.sin(th_at), np.cos(th_at)])
    return xy, t_erg, theta


def test_the_offset_is_found_with_the_known_spindle_angle():
    t = np.arange(0.0, 10.0, 0.01)
    xy, t_erg, theta = spindle_and_crank(t, 10.046, cadence_drift=1.0)
    m = sync_mocap_to_crank(t, xy, t_erg, theta, angle_offset_rad=0.0, monotonic=False)
    assert m.offset_s == pytest.approx(10.046, abs=2e-3)
    assert m.details["revolution_contrast"] > 10


def test_a_perfectly_steady_cadence_cannot_say_which_revolution():
    t = np.arange(0.0, 10.0, 0.01)
    xy, t_erg, theta = spindle_and_crank(t, 10.046, cadence_drift=0.0)
    with pytest.raises(NotSynchronisable, match="which revolution"):
        sync_mocap_to_crank(t, xy, t_erg, theta, angle_offset_rad=0.0, monotonic=False)


@pytest.fixture(scope="module")
def sit_stand(real_dir):  # noqa: ANN001, ANN201
    return read_recording(real_dir / f"{SIT_STAND}.smr")


def pedal_force_in_lab(rec, zero: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # noqa: ANN001
    """Crank angle (channel - zero) and the right pedal force resolved in the sagittal plane
    (forward, up), tangential positive forward and radial positive towards the axle."""
    t = rec.stream("crank_angle").time
    theta = rec.stream("crank_angle").data["crank_angle_rad"].to_numpy() - zero
    tan = rec.stream("tangential_force").data["right_tangential_force_N"].to_numpy()
    rad = rec.stream("radial_force").data["right_radial_force_N"].to_numpy()
    e_r = np.column_stack([np.sin(theta), np.cos(theta)])  # along the crank, outwards
    e_t = np.column_stack([np.cos(theta), -np.sin(theta)])  # forward rotation
    return t, np.mod(theta, 2 * math.pi), tan[:, None] * e_t - rad[:, None] * e_r


def test_the_spike2_angle_zero_makes_the_feet_push_down(sit_stand):
    """Table 3.2 / DESIGN: 0 = right crank at TDC. With the channel's zero the right foot's
    force points down at rest and in every 30-deg bin of the pedalling cycle; read as the
    right crank's angle itself it would pull its pedal up."""
    t, theta, force = pedal_force_in_lab(sit_stand, SPIKE2_ANGLE_AT_RIGHT_TDC_RAD)
    for rest in (t < 1.5, t > 25.0):
        f = force[rest].mean(axis=0)
        assert math.degrees(math.atan2(-f[0], -f[1])) == pytest.approx(0.0, abs=10.0)
    pedalling = (t > 5.0) & (t < 23.0)
    bins = (theta[pedalling] // math.radians(30)).astype(int)
    for b in range(12):
        f = force[pedalling][bins == b].mean(axis=0)
        assert f[1] < 0 and abs(f[0]) < abs(f[1]), (b, f)
    _, theta0, up_force = pedal_force_in_lab(sit_stand, 0.0)
    assert up_force[t < 1.5].mean(axis=0)[1] > 200  # the wrong zero: a foot pulling up


def test_the_left_pedal_channels_of_the_sit_stand_file_are_dead(sit_stand):
    tan = sit_stand.stream("tangential_force").data
    assert "no measurement" in dead_force_channel(tan["left_tangential_force_N"])
    assert dead_force_channel(tan["right_tangential_force_N"]) is None
