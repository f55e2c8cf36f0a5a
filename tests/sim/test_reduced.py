"""Minimal-coordinate fixed-hip ergometer (worker.sim.reduced) against its constrained parent:
the lift closes the loops, the reduced dynamics are the parent's dynamics (independent KKT
solve), recovered pedal forces equal the parent's multipliers, energy is conserved."""

import numpy as np
import pytest

from worker.sim.anthropometry import AthleteBody
from worker.sim.bicycle import Bicycle
from worker.sim.ergometer import build_ergometer_minimal
from worker.sim.forward import accelerations, simulate, total_energy


@pytest.fixture(scope="module")
def model():
    return build_ergometer_minimal(AthleteBody(), Bicycle())


def states(model, n=5, seed=3):
    """Random poses near the default with random rates and torques."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        m = model.q_default + np.r_[rng.uniform(-3, 3), rng.uniform(-0.2, 0.2, 2)]
        md = np.r_[rng.uniform(0, 15), rng.uniform(-5, 5, 2)]
        yield m, md, rng.uniform(-80, 80, model.n_tau)


def test_lift_closes_the_loops_and_project_inverts_it(model):
    par, p = model.parent, model.p_default
    assert model.n_q == 3 and model.n_c == 0 and par.n_q - par.n_c == 3
    for m, md, _ in states(model):
        mdd = np.array([2.0, -1.0, 3.0])
        q, qd, qdd = (np.asarray(v).ravel() for v in model.lift(m, md, mdd, p))
        assert np.abs(np.asarray(par.constraints(q, p))).max() < 1e-12
        assert np.abs(np.asarray(par.constraint_velocity(q, qd, p))).max() < 1e-12
        assert np.abs(np.asarray(par.constraint_acceleration(q, qd, qdd, p))).max() < 1e-10
        back = [np.asarray(v).ravel() for v in model.project(q, qd, qdd, p)]
        for a, b in zip(back, (m, md, mdd), strict=True):
            np.testing.assert_allclose(a, b, atol=1e-10)
        # the limit rows are the parent's joint coordinates and rates
        lim = np.asarray(model.limits(m, md, p)).ravel()
        np.testing.assert_allclose(lim, np.r_[q[1:], qd[1:]], atol=1e-12)


def test_reduced_dynamics_equal_the_parents_kkt_solution(model):
    """Forward dynamics in m, lifted, against the parent's own [M Φᵀ; Φ 0] solve; the pedal
    forces the reduced model derives equal the parent's multipliers."""
    par, p = model.parent, model.param(crank_load=5.0)
    for m, md, tau in states(model):
        mdd, _ = accelerations(model, m, md, tau, np.zeros(0), p)
        q, qd, qdd = (np.asarray(v).ravel() for v in model.lift(m, md, mdd, p))
        qdd_par, lam_par = accelerations(par, q, qd, tau, np.zeros(0), p)
        np.testing.assert_allclose(qdd, qdd_par, rtol=1e-8, atol=1e-8)
        d = model.derived(q=m, qd=md, qdd=mdd, tau=tau, lam=np.zeros(0), s=np.zeros(0), p=p)
        dp = par.derived(q=q, qd=qd, qdd=qdd_par, tau=tau, lam=lam_par, s=np.zeros(0), p=p)
        for k in ("crank_torque", "pedal_force_radial_r", "pedal_force_propulsive_l"):
            assert float(d[k]) == pytest.approx(float(dp[k]), rel=1e-8, abs=1e-6)
        np.testing.assert_allclose(
            np.asarray(d["joint_angle"]).ravel(), q[1:], atol=1e-12
        )  # the ergometer's joint angles are its parent's coordinates
        for i, n in enumerate(par.q_names[1:], start=1):  # and are outputs by their names
            assert float(d[n]) == pytest.approx(q[i], abs=1e-12)
            assert float(d[f"{n}_dot"]) == pytest.approx(qd[i], abs=1e-12)


def min_knee(model, tr, p) -> float:
    th = np.array([np.asarray(model.joint_angles(q, p)).ravel() for q in tr.q])
    return float(th[:, [1, 4]].min())


def test_energy_conserved_and_work_energy_identity(model):
    """Within the knee bound (>= 0.25 rad): at a straight knee the inverse kinematics has its
    branch point and the chain cannot be described by these coordinates (module docstring);
    the OCP's knee limit keeps every solution away from it."""
    p = model.param(passive_scale=0.0, crank_inertia=0.5)
    qd0 = np.array([4.0, 0.0, 0.0])
    tr = simulate(model, model.q_default, qd0, 0.2, p=p, n_out=51)
    assert min_knee(model, tr, p) > 0.25
    E = total_energy(model, tr, p)
    assert np.ptp(E) < 1e-6 * max(1.0, abs(E[0]))
    rng = np.random.default_rng(1)
    amp, freq = rng.uniform(-30, 30, model.n_tau), rng.uniform(2, 6, model.n_tau)
    p = model.p_default
    tr = simulate(
        model, model.q_default, qd0, 0.2, p=p, tau=lambda t, q, qd: amp * np.sin(freq * t)
    )
    assert min_knee(model, tr, p) > 0.25
    E = total_energy(model, tr, p)
    gap = (E - E[0]) - (tr.work_joint + tr.work_ext)
    assert np.abs(tr.work_joint).max() > 1.0
    assert np.abs(gap).max() < 1e-6 * np.abs(tr.work_joint).max()
