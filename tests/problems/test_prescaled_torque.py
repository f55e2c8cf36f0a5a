"""The thesis's pre-scaled torque model (T_s = T_pre x capacity factor, worker.problems.phase)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from worker.problems import ErgometerPredictiveSettings, SolverSettings, run
from worker.problems import ergometer_predictive as ep
from worker.problems.audit import p_model
from worker.problems.phase import applied_torque_function, capacity, prescale_guess_torques


def _settings(**kw) -> ErgometerPredictiveSettings:
    return ErgometerPredictiveSettings(
        duration=1.0,
        guess_final_angle=4.0,
        torque_model="prescaled",
        solver=SolverSettings(mesh=15, max_meshes=1, refine=False),
        **kw,
    )


def _capacities(spec, q, qd, pm):
    m = spec.model
    sq, sqd, sp = ca.SX.sym("q", m.n_q), ca.SX.sym("qd", m.n_q), ca.SX.sym("p", len(pm))
    cp, cn = capacity(m, sq, sqd, sp, spec.capacity_eps)
    F = ca.Function("c", [sq, sqd, sp], [cp, cn]).map(q.shape[1])
    return (np.asarray(v) for v in F(q, qd, pm))


def test_isometric_state_bounds_and_no_capacity_rows():
    built = ep.build(_settings())
    ph = built.ocp.phases[0]
    m = built.specs["ride"].model
    for n, a in zip(m.tau_names, m.actuators, strict=True):
        i = ph.states.index(f"tau_{n}")
        assert ph.xlb[i] == pytest.approx(-a.c1_neg) and ph.xub[i] == pytest.approx(a.c1_pos)
    cap = ep.build(ErgometerPredictiveSettings(duration=1.0)).ocp.phases[0]
    assert len(cap.h_lb) - len(ph.h_lb) == 2 * m.n_tau  # the 2 n_tau inequalities are gone


def test_guess_conversion_reproduces_the_applied_torque():
    """Applied torques from inverse dynamics -> T_pre -> T_s gives them back wherever T_pre is
    inside the isometric bounds (elsewhere the capacity caps them, as it must)."""
    built = ep.build(_settings())
    spec, pm = built.specs["ride"], built.p_model["ride"]
    m = spec.model
    raw = ep.ergometer_guess(m, pm, 1.0, np.radians(75), 4.0).phases["ride"]
    values = dict(raw.values)
    prescale_guess_torques(values, spec, pm, raw.t)
    q = np.vstack([values[n] for n in m.q_names])
    qd = np.vstack([values[f"{n}_dot"] for n in m.q_names])
    pre = np.vstack([values[f"tau_{n}"] for n in m.tau_names])
    applied = np.vstack([raw.values[f"tau_{n}"] for n in m.tau_names])
    t_s = np.asarray(applied_torque_function(spec).map(q.shape[1])(q, qd, pre, pm))
    c1p = np.array([a.c1_pos for a in m.actuators])[:, None]
    c1n = np.array([a.c1_neg for a in m.actuators])[:, None]
    inside = (pre < c1p - 1e-6) & (pre > -c1n + 1e-6) & (np.abs(pre) > 10.0)
    assert inside.sum() > 100
    # the smooth sign split (width 2 N m) is the only difference away from tau = 0
    np.testing.assert_allclose(t_s[inside], applied[inside], rtol=2e-3, atol=0.5)


def test_solution_respects_capacity_and_reports_applied_torque():
    pr = run(ep.PROBLEM, _settings())
    assert pr.result.success
    spec = ep.build(_settings()).specs["ride"]
    tr = pr.result.phases["ride"]
    m = spec.model
    q = tr.frame[m.q_names].to_numpy().T
    qd = tr.frame[[f"{n}_dot" for n in m.q_names]].to_numpy().T
    pre = tr.frame[[f"tau_{n}" for n in m.tau_names]].to_numpy().T
    pm = p_model(spec, np.array(list(pr.result.parameters.values())))
    cp, cn = _capacities(spec, q, qd, pm)
    applied = pr.derived["ride"][[f"active_torque_{n}" for n in m.tau_names]].to_numpy().T
    # derived outputs carry T_s, not the state, and T_s stays within the capacity
    t_s = np.asarray(applied_torque_function(spec).map(q.shape[1])(q, qd, pre, pm))
    np.testing.assert_allclose(applied, t_s, atol=1e-9)
    assert np.all(applied <= cp + 1.0) and np.all(-applied <= cn + 1.0)  # 1 N m: sign split
    assert np.abs(pre).max() > 50.0  # the athlete actually pushes
    assert pr.summary["final_crank_angle"] > pr.result.phase().frame["crank"].iloc[0] + 1.0
    assert not pr.audit["flagged"]
