"""Anderson (eq. 3.8, Table 3.3) and upper-limb (eq. 3.9) scaling against their definitions."""

import casadi as ca
import numpy as np
import pytest

from worker.sim.active_torque import (
    ANDERSON,
    UPPER_T_ISO_ONE_ARM,
    VELOCITY_BLEND_MAX_ERROR,
    anderson_torque,
    anderson_velocity_factor,
    joint_actuator,
    upper_velocity_factor,
)
from worker.sim.anthropometry import AthleteBody


def piecewise_anderson(w, p):
    """Eq. 3.8 exactly as printed (hard switch at ω = 0)."""
    num = lambda s: 2 * p.c4 * p.c5 + s * w * (p.c5 - 3 * p.c4)  # noqa: E731
    den = lambda s: 2 * p.c4 * p.c5 + s * w * (2 * p.c5 - 4 * p.c4)  # noqa: E731
    return np.where(w >= 0, num(1) / den(1), num(-1) / den(-1) * (1 - p.c6 * w))


def piecewise_upper(w, wm=10.0, g=3.0, s=2.0, tr=1.5):
    con = (wm - w) / (wm + g * w)
    ecc = ((1 - tr) * wm + s * w * tr * (g + 1)) / ((1 - tr) * wm + s * w * (g + 1))
    return np.where(w >= 0, con, ecc)


@pytest.mark.parametrize("group", list(ANDERSON))
def test_table_3_3_definitions(group):
    p = ANDERSON[group]
    tol = VELOCITY_BLEND_MAX_ERROR
    # C1 at θ = C3, ω = 0 (maximum isometric torque)
    assert anderson_torque(p.c3, 0.0, p) == pytest.approx(p.c1, rel=tol)
    # the angle factor peaks at C3 and vanishes at ±π/(2 C2) from it
    assert anderson_torque(p.c3 + 0.2, 0.0, p) < anderson_torque(p.c3, 0.0, p)
    assert anderson_torque(p.c3 + np.pi / (2 * p.c2), 0.0, p) == pytest.approx(0, abs=1e-9)
    # 75 % at ω = C4 and 50 % at ω = C5 (concentric)
    assert anderson_velocity_factor(p.c4, p) == pytest.approx(0.75, abs=tol)
    assert anderson_velocity_factor(p.c5, p) == pytest.approx(0.50, abs=tol)
    # eccentric side: concentric shape mirrored, times (1 + C6 |ω|)
    for u in (0.5, 1.0, 2.0):
        mirrored = anderson_velocity_factor(u, p)
        assert anderson_velocity_factor(-u, p) == pytest.approx(mirrored * (1 + p.c6 * u), abs=tol)
        assert anderson_velocity_factor(-u, p) > anderson_velocity_factor(u, p)


@pytest.mark.parametrize("group", list(ANDERSON))
def test_smooth_blend_error_bound_and_smoothness(group):
    p = ANDERSON[group]
    w = np.linspace(-20, 20, 20001)
    err = np.abs(anderson_velocity_factor(w, p) - piecewise_anderson(w, p))
    assert err.max() <= VELOCITY_BLEND_MAX_ERROR
    # away from the switch the smooth form is the piecewise one
    far = np.abs(w) > 0.5
    assert err[far].max() < 1e-3
    # C1: derivative continuous across 0 (finite differences on both sides agree)
    h = 1e-6
    d = [
        (anderson_velocity_factor(x + h, p) - anderson_velocity_factor(x - h, p)) / (2 * h)
        for x in (-1e-4, 0.0, 1e-4)
    ]
    assert abs(d[0] - d[1]) < 0.2 and abs(d[2] - d[1]) < 0.2


def test_upper_limb_eq_3_9():
    w = np.linspace(-20, 20, 20001)
    assert np.abs(upper_velocity_factor(w) - piecewise_upper(w)).max() <= VELOCITY_BLEND_MAX_ERROR
    assert upper_velocity_factor(0.0) == pytest.approx(1.0, abs=VELOCITY_BLEND_MAX_ERROR)
    assert upper_velocity_factor(10.0) == pytest.approx(0.0, abs=1e-6)  # ω_max
    assert upper_velocity_factor(-1e4) == pytest.approx(1.5, rel=1e-2)  # Tr at fast lengthening


def test_capacity_sign_selection_sides_and_lumped_arms():
    a = AthleteBody(strength={"left": {"knee": 0.8}, "c1": {"hip_ext": 400.0}})
    kr, kl = joint_actuator(a, "knee", "right"), joint_actuator(a, "knee", "left")
    th = ANDERSON["knee_ext"].c3
    # (capacities carry the smooth floor at 0, < 0.01 N m here)
    assert kl.capacity_neg(th, 0.0) == pytest.approx(0.8 * kr.capacity_neg(th, 0.0), abs=0.01)
    assert joint_actuator(a, "hip", "right").c1_neg == 400.0
    # knee extending (θ̇ < 0) is concentric for the extensors, flexing (θ̇ > 0) eccentric
    c6 = ANDERSON["knee_ext"].c6
    assert kr.capacity_neg(th, -2.0) < kr.capacity_neg(th, 0.0)
    assert kr.capacity_neg(th, 2.0) / kr.capacity_neg(th, -2.0) == pytest.approx(
        1 + 2 * c6, rel=1e-4
    )
    assert kr.capacity_pos(0.5, 2.0) < kr.capacity_pos(0.5, 0.0)  # flexors shortening
    # torque sign selects the group: +τ flexors, -τ extensors
    assert kr.capacity_by_sign(th, 0.0, 50.0) == pytest.approx(kr.capacity_pos(th, 0.0), rel=1e-6)
    assert kr.capacity_by_sign(th, 0.0, -50.0) == pytest.approx(kr.capacity_neg(th, 0.0), rel=1e-6)
    # lumped arm pair: twice one arm
    el = joint_actuator(a, "elbow", "both")
    assert el.c1_pos == 2 * UPPER_T_ISO_ONE_ARM["elbow_flex"]


def test_symbolic_and_numeric_agree():
    act = joint_actuator(AthleteBody(), "hip", "right")
    th, om, tau = ca.SX.sym("th"), ca.SX.sym("om"), ca.SX.sym("tau")
    f = ca.Function("f", [th, om, tau], [act.capacity_by_sign(th, om, tau)])
    for x in [(0.5, 1.0, 20.0), (1.2, -3.0, -40.0), (0.0, 0.0, 0.0)]:
        assert float(f(*x)) == pytest.approx(float(act.capacity_by_sign(*x)), rel=1e-12)
    # gradient exists everywhere (smooth), including at ω = 0
    g = ca.Function("g", [th, om, tau], [ca.gradient(act.capacity_by_sign(th, om, tau), om)])
    assert np.isfinite(float(g(0.5, 0.0, 10.0)))


def test_capacities_never_negative_and_close_to_the_formula_where_positive():
    a = AthleteBody()
    th = np.linspace(-1.0, 2.7, 75)
    om = np.linspace(-12, 12, 49)
    T, W = np.meshgrid(th, om)
    for joint in ("hip", "knee", "ankle", "shoulder", "elbow", "wrist"):
        act = joint_actuator(
            a, joint, "both" if joint in ("shoulder", "elbow", "wrist") else "right"
        )
        for cap in (act.capacity_pos(T, W), act.capacity_neg(T, W)):
            assert np.all(cap > 0)
    act = joint_actuator(a, "knee", "right")
    raw = anderson_torque(1.133, 1.0, ANDERSON["knee_ext"])
    assert act.capacity_neg(1.133, -1.0) == pytest.approx(raw, abs=0.01)
