"""Steady-pedalling tracking without a solve (issue 17, item 3): the window of whole crank
revolutions, the left pedal under the equal-legs assumption, and whether a trial can tell
the crank inertia at all. Expected values are built here from closed forms."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from pydantic import ValidationError

from backend.compare.equal_legs import left_from_right, with_equal_legs_torque
from worker.problems import ErgometerTrackingSettings
from worker.problems import ergometer_tracking as et

RATE = 100.0  # Hz
OMEGA = 2 * np.pi * 70 / 60  # rad/s, 70 rpm


def pedalling(inertia: float | None, seconds: float = 6.0, seed: int = 0) -> dict:
    """A trial at 70 rpm: pedal torque 22 + 20 sin(2θ) N·m. With `inertia`, the crank is a
    flywheel against a constant brake of 22 N·m (I θ̈ = torque − 22); with None, a
    speed-controlled ergometer holds 70 rpm whatever the torque (plus angle noise)."""
    t = np.arange(0.0, seconds, 1.0 / RATE)
    theta = OMEGA * t
    if inertia is not None:  # small-perturbation solution: θ̈ = 20 sin(2 Ω t) / I
        theta = theta - 20 / (inertia * (2 * OMEGA) ** 2) * np.sin(2 * OMEGA * t)
    else:
        theta = theta + np.random.default_rng(seed).normal(0.0, 2e-4, len(t))
    torque = 22 + 20 * np.sin(2 * OMEGA * t)
    zeros = np.zeros(len(t)).tolist()
    return {
        "t": t.tolist(),
        "crank": (theta + 3.0).tolist(),
        "crank_torque": torque.tolist(),
        "hip": zeros,
        "knee": (np.ones(len(t))).tolist(),
        "ankle": zeros,
    }


def test_revolutions_pick_whole_crank_turns():
    s = ErgometerTrackingSettings(trial=pedalling(None), revolutions=3)
    t, vals, window = et.fitted_window(s)
    assert window == pytest.approx(3 * 2 * np.pi / OMEGA, abs=0.005)  # 2.571 s at 70 rpm
    assert vals[-1, 0] - vals[0, 0] == pytest.approx(3 * 2 * np.pi, abs=OMEGA / RATE)
    assert t[-1] >= window > t[-2]


def test_a_window_must_fit_the_trial():
    with pytest.raises(ValidationError, match="holds 6.99 revolutions"):
        ErgometerTrackingSettings(trial=pedalling(None), revolutions=8)
    with pytest.raises(ValidationError, match="duration or revolutions"):
        ErgometerTrackingSettings(trial=pedalling(None), revolutions=2, duration=1.0)


def test_the_left_pedal_is_the_right_half_a_turn_apart():
    t = np.arange(0.0, 3.0, 0.01)
    theta = OMEGA * t
    right = 30 + 30 * np.sin(theta)  # the right pushes in its downstroke
    left = left_from_right(theta, right)
    expected = 30 + 30 * np.sin(theta - np.pi)
    assert np.abs(left - expected).max() < 0.05  # N·m: interpolation between 10-ms samples
    # before half a turn is recorded, the half turn after stands in
    first = theta < np.pi
    assert np.isfinite(left[first]).all()
    frame = with_equal_legs_torque(pd.DataFrame({"crank_angle": theta, "right_torque": right}))
    assert frame.attrs["torque_source"] == "right pedal, equal legs"
    np.testing.assert_allclose(frame["crank_torque"], right + left)


def test_a_flywheel_trial_tells_its_inertia():
    evidence = et.inertia_evidence(
        *et.fitted_window(ErgometerTrackingSettings(trial=pedalling(inertia=30.0)))[:2]
    )
    assert evidence["determined"]
    assert evidence["inertia"] == pytest.approx(30.0, rel=0.05)
    assert evidence["share"] > 0.99


def sprint_from_rest(inertia: float, seed: int, seconds: float = 4.0) -> dict:
    """A flywheel sprint: torque 400 e^(−t/1.2 s) N·m, I θ̈ = torque from rest (closed form),
    with a power meter's noise: crank 0.005 rad, torque 5 N·m (synthetic_trial's)."""
    t = np.arange(0.0, seconds, 1.0 / RATE)
    t0, tau = 400.0, 1.2
    theta = t0 * tau / inertia * (t - tau * (1 - np.exp(-t / tau)))
    rng = np.random.default_rng(seed)
    zeros = np.zeros(len(t)).tolist()
    return {
        "t": t.tolist(),
        "crank": (1.0 + theta + rng.normal(0.0, 0.005, len(t))).tolist(),
        "crank_torque": (t0 * np.exp(-t / tau) + rng.normal(0.0, 5.0, len(t))).tolist(),
        "hip": zeros,
        "knee": np.ones(len(t)).tolist(),
        "ankle": zeros,
    }


@pytest.mark.parametrize("seed", range(8))
def test_a_sprint_from_rest_tells_its_inertia_within_one_percent(seed):
    """The cadence at the trial's start is not taken from the filtered derivative there (its
    least accurate value: it moved the inertia by up to 4.5 % on these trials)."""
    trial = sprint_from_rest(33.5, seed)
    evidence = et.inertia_evidence(
        *et.fitted_window(ErgometerTrackingSettings(trial=trial))[:2], brake=False
    )
    assert evidence["determined"]
    assert evidence["inertia"] == pytest.approx(33.5, rel=0.01)


def test_a_speed_controlled_trial_says_its_inertia_is_not_measured():
    evidence = et.inertia_evidence(
        *et.fitted_window(ErgometerTrackingSettings(trial=pedalling(inertia=None)))[:2]
    )
    assert not evidence["determined"]
    assert "not measurable" in evidence["reason"]


def test_the_brake_at_a_steady_cadence_is_its_sum_only():
    s = ErgometerTrackingSettings(trial=pedalling(None), fit_load=True)
    t, vals, _ = et.fitted_window(s)
    brake = et.brake_summary({"crank_load": 10.0, "crank_viscous": 1.5}, t, vals)
    assert brake["at_mean_cadence"] == pytest.approx(10.0 + 1.5 * OMEGA, rel=1e-3)
    assert brake["measured_mean_torque"] == pytest.approx(22.0, abs=0.5)
    assert brake["mean_cadence_rpm"] == pytest.approx(70.0, rel=1e-3)
    assert not brake["split_determined"] and "not separable" in brake["reason"]


def test_fit_load_frees_the_brake_within_its_bounds():
    s = ErgometerTrackingSettings(
        trial=pedalling(None), fit_load=True, load_viscous_bounds=(-5.0, 5.0)
    )
    built = et.build(s)
    lo, hi = built.ocp.p_bounds["crank_viscous"]
    assert (lo, hi) == (-5.0, 5.0)
    assert built.ocp.p_bounds["crank_load"] == (0.0, 300.0)
    assert built.guess.p["crank_load"] == pytest.approx(22.0, abs=0.5)  # the mean torque
    fixed = et.build(ErgometerTrackingSettings(trial=pedalling(None)))
    assert fixed.ocp.p_bounds["crank_load"] == (0.0, 0.0)


def test_an_inertia_the_trial_tells_is_held_in_the_fit():
    """The ergometer's inertia from its own torque and crank angle (momentum balance), not
    traded against the rider model's torque; `inertia_from="fit"` is the thesis's free
    parameter, and a trial that cannot tell it leaves it free."""
    trial = pedalling(inertia=30.0)  # a flywheel against a 22 N·m brake
    held = et.build(ErgometerTrackingSettings(trial=trial, fit_load=True))
    lo, hi = held.ocp.p_bounds["crank_inertia"]
    assert lo == hi == pytest.approx(30.0, rel=0.05)
    free = et.build(ErgometerTrackingSettings(trial=trial, fit_load=True, inertia_from="fit"))
    assert free.ocp.p_bounds["crank_inertia"] == (5.0, 80.0)
    # the flywheel alone cannot explain a trial that holds its cadence against a brake
    flywheel_only = et.build(ErgometerTrackingSettings(trial=trial))
    assert flywheel_only.ocp.p_bounds["crank_inertia"] == (5.0, 80.0)
    untold = et.build(ErgometerTrackingSettings(trial=pedalling(inertia=None)))
    assert untold.ocp.p_bounds["crank_inertia"] == (5.0, 80.0)
