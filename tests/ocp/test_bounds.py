"""Where a trajectory rides its bounds (worker/ocp/bounds.py), on hand-built signals whose
stretches on a bound are known by construction."""

from __future__ import annotations

import numpy as np
import pytest

from worker.ocp.bounds import Bounded, bridged, riding, runs

T = np.linspace(0.0, 5.0, 501)  # 10 ms grid


def _ramp_clipped(upper: float) -> np.ndarray:
    """Rises 0 -> 10 over [0, 5] s as 2 t, clipped at `upper`."""
    return np.minimum(2.0 * T, upper)


def test_a_signal_clipped_at_its_upper_bound_reports_exactly_the_clipped_stretch():
    # 2 t reaches 6 at t = 3 s: on the bound from 3 s to the end, 2 s of 5 s
    var = Bounded("crank_dot", _ramp_clipped(6.0), 0.0, 6.0)
    (r,) = riding(T, var)
    assert r.side == "upper" and r.stretches == 1
    assert r.first == pytest.approx(3.0) and r.last == pytest.approx(5.0)
    assert r.time == pytest.approx(2.0) and r.fraction == pytest.approx(0.4)


def test_a_stretch_in_the_middle_and_two_stretches_add_up():
    v = np.sin(2 * np.pi * T / 5.0)  # peaks at 1.25 s, troughs at 3.75 s
    var = Bounded("x", np.clip(v, -0.5, 0.5), -0.5, 0.5)
    out = {r.side: r for r in riding(T, var)}
    # |sin| >= 0.5 on [5/12, 25/12] s and [35/12, 55/12] s: 5/3 s each
    up, down = out["upper"], out["lower"]
    assert up.first == pytest.approx(5 / 12, abs=0.01) and up.last == pytest.approx(
        25 / 12, abs=0.01
    )
    assert up.time == pytest.approx(5 / 3, abs=0.02)
    assert down.first == pytest.approx(35 / 12, abs=0.01)
    assert down.time == pytest.approx(5 / 3, abs=0.02)
    two = Bounded("x", np.clip(np.sin(4 * np.pi * T / 5.0), -0.5, 0.5), -0.5, 0.5)
    up2 = next(r for r in riding(T, two) if r.side == "upper")
    assert up2.stretches == 2 and up2.time == pytest.approx(2 * 5 / 6, abs=0.03)


def test_a_bound_touched_at_one_node_is_not_riding_it():
    v = 1.0 - 10.0 * np.abs(T - 2.5)  # turns at exactly 1.0 on the node t = 2.5 s
    assert riding(T, Bounded("knee_r_dot", v, -30.0, 1.0)) == []
    # an initial state fixed at its bound, then leaving it (a crank starting from rest)
    assert riding(T, Bounded("crank_dot", 2.0 * T, 0.0, 20.0)) == []


def test_short_or_sparse_contacts_are_not_reported():
    # 3 points (20 ms) on the bound: below 2 % of the 5 s duration (100 ms)
    v = np.where((T >= 2.0) & (T <= 2.02), 1.0, 0.0)
    assert riding(T, Bounded("x", v, -1.0, 1.0)) == []
    # 110 ms on the bound is reported
    v = np.where((T >= 2.0) & (T <= 2.11), 1.0, 0.0)
    (r,) = riding(T, Bounded("x", v, -1.0, 1.0))
    assert r.time == pytest.approx(0.11)
    # two points a long time apart (a coarse grid) are not a stretch
    coarse = np.array([0.0, 1.0, 2.0, 3.0])
    assert riding(coarse, Bounded("x", np.array([0.0, 0.0, 1.0, 1.0]), -1.0, 1.0)) == []


def test_within_a_thousandth_of_the_range_is_on_the_bound():
    near = np.full_like(T, 20.0 - 0.5e-3 * 20.0)  # 0.01 rad/s below 20 rad/s
    (r,) = riding(T, Bounded("crank_dot", near, 0.0, 20.0))
    assert r.time == pytest.approx(5.0)
    off = np.full_like(T, 20.0 - 2e-3 * 20.0)
    assert riding(T, Bounded("crank_dot", off, 0.0, 20.0)) == []
    beyond = np.full_like(T, 20.0 + 1e-6)  # IPOPT's bound relaxation
    assert riding(T, Bounded("crank_dot", beyond, 0.0, 20.0))[0].side == "upper"


def test_time_varying_bounds_such_as_a_torque_capacity():
    cap = 200.0 + 50.0 * np.cos(T)  # N·m, changes with the motion
    tau = np.where((T >= 1.0) & (T <= 2.5), cap, 0.5 * cap)
    (r,) = riding(T, Bounded("tau_knee_r", tau, -cap, cap))
    assert (r.side, r.first, r.last) == ("upper", pytest.approx(1.0), pytest.approx(2.5))
    assert np.all(np.isin(np.flatnonzero((T >= 1.0) & (T <= 2.5)), r.points))


def test_one_sided_and_fixed_bounds():
    clearance = np.where(T >= 4.0, 0.0, 0.03)  # m, at its lower bound 0 for the last second
    (r,) = riding(T, Bounded("hip_seat", clearance, 0.0, np.inf, scale=0.05))
    assert r.side == "lower" and r.time == pytest.approx(1.0)
    assert riding(T, Bounded("p", np.ones_like(T), 1.0, 1.0)) == []
    assert riding(T, Bounded("free", np.ones_like(T), -np.inf, np.inf)) == []


def test_runs_are_maximal_and_inclusive_and_a_dip_of_two_points_does_not_break_them():
    assert runs(np.array([0, 1, 1, 0, 1, 0, 0, 1], bool)) == [(1, 2), (4, 4), (7, 7)]
    assert runs(np.zeros(3, bool)) == []
    assert bridged([(1, 2), (4, 4), (7, 7), (11, 12)]) == [(1, 7), (11, 12)]


def test_a_stretch_with_one_point_just_off_the_bound_is_one_stretch():
    v = _ramp_clipped(6.0)
    v[350] = 6.0 * (1 - 2e-3)  # 3.5 s: 0.2 % below the bound at one point
    (r,) = riding(T, Bounded("crank_dot", v, 0.0, 6.0))
    assert (r.stretches, r.first, r.time) == (1, pytest.approx(3.0), pytest.approx(2.0))
