"""Minimal-coordinate form of a closed-chain model (embedding / Maggi's formulation).

The constrained models (multibody.py) use redundant joint coordinates q with loop closures
φ(q) = 0 and multipliers λ. When the loops can be closed in closed form, q = g(m) for a
smaller set of independent coordinates m (ergometer: crank angle and the two absolute foot
angles; the knee, hip and ankle follow from two-link inverse kinematics, `cyclist.leg_ik`).
Then with G = ∂g/∂m (Φ_q G ≡ 0 because φ(g(m)) ≡ 0):

    q̇ = G ṁ,   q̈ = G m̈ + Ġ ṁ,   Gᵀ r(g(m), q̇, q̈, τ, λ, s, p) = Gᵀ r(..., λ = 0) = 0

(the constraint forces Φ_qᵀ λ do no virtual work along the admissible motions). This is the
same dynamics with n_m equations and no λ, no loop band and no drift: every collocation point
closes the loops exactly. Derived outputs that need the constraint forces (pedal forces,
crank torque) recover λ from the full residual by least squares,
    Φ_qᵀ λ = -r(..., λ = 0)   (exact when the reduced equations hold; r(λ=0) ∈ range Φ_qᵀ).
The joint bounds of the parent's coordinates become path constraints (`limits`).
Why it pays (ergometer predictive, 5.5 s, Hermite-Simpson, IPOPT/MUMPS, this 2-core VM): the
parent formulation needed a 1 mm band on the first mesh and 1024 s for 100 -> 200 -> 400
intervals without converging; the reduced one converged on 50 -> 100 -> 200 in 110 s
(objective change 0.08 % from 100 to 200; bench/bench_problems.py, README).
The inverse kinematics has a branch point at a straight knee (G ∝ 1/sin(knee)); the knee's
lower bound (0.25 rad, Table A.1 raised, limits.JOINT_BOUNDS) keeps every point away from it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import casadi as ca
import numpy as np

from worker.sim.multibody import EnergyTerms, FunctionMaker, MultibodyModel, energy_functions

RATE_LIMIT_SCALE = 10.0  # rad/s, scale of the joint-rate limit rows


def reduce_model(
    parent: MultibodyModel,
    name: str,
    m_names: list[str],
    q_of_m: Callable[[ca.SX, ca.SX], ca.SX],
    m_of_q: Callable[[ca.SX, ca.SX], ca.SX],
    m_lower: np.ndarray,
    m_upper: np.ndarray,
    md_lower: np.ndarray,
    md_upper: np.ndarray,
    description: dict[str, str] | None = None,
    residual_outputs: dict[str, int] | None = None,
) -> MultibodyModel:
    """The parent model in coordinates m with q = q_of_m(m, p); m_of_q is its left inverse
    (used to turn parent-coordinate guesses and trials into m). residual_outputs: derived
    outputs that equal one row of the parent's residual at λ = 0 (name -> parent coordinate
    index), computed from that row instead of from the least-squares λ: much cheaper inside
    an objective (the tracking problem's crank torque)."""
    nm, nq, nt = len(m_names), parent.n_q, parent.n_tau
    m, md, mdd = ca.SX.sym("m", nm), ca.SX.sym("md", nm), ca.SX.sym("mdd", nm)
    tau, s = ca.SX.sym("tau", nt), ca.SX.sym("s", parent.n_s)
    p = ca.SX.sym("p", len(parent.p_names))
    lam0 = ca.SX(0, 1)
    q = q_of_m(m, p)
    G = ca.jacobian(q, m)
    qd = ca.mtimes(G, md)
    qdd_bias = ca.jtimes(qd, m, md)  # Ġ ṁ
    qdd = ca.mtimes(G, mdd) + qdd_bias
    zeros_c = ca.SX.zeros(parent.n_c)
    r0 = parent.residual(q, qd, qdd, tau, zeros_c, s, p)
    res = ca.mtimes(G.T, r0)
    M = parent.mass_matrix(q, p)
    mass = ca.mtimes([G.T, M, G])
    bias = ca.mtimes(G.T, ca.mtimes(M, qdd_bias) + parent.bias(q, qd, tau, s, p))
    phiq = parent.constraint_jacobian(q, p)
    lam = -ca.solve(ca.mtimes(phiq, phiq.T), ca.mtimes(phiq, r0)) if parent.n_c else zeros_c
    T, V = parent.energy(q, qd, p)
    E = T + V
    dEdt = ca.dot(ca.gradient(E, m), md) + ca.dot(ca.gradient(E, md), mdd)
    p_joint, p_ext = parent.power(q, qd, tau, s, p)
    cap_pos, cap_neg = parent.torque_capacity(q, qd, p)
    theta = parent.joint_angles(q, p)
    theta_dot = parent.joint_velocities(q, qd, p)
    # parent coordinates that are not coordinates here (the legs' joint angles)
    lim_idx = [i for i, n in enumerate(parent.q_names) if n not in set(m_names)]
    d_out = parent.derived(q=q, qd=qd, qdd=qdd, tau=tau, lam=lam, s=s, p=p)
    d_names = list(parent.derived.name_out())
    for out_name, row in (residual_outputs or {}).items():
        d_out[out_name] = r0[row]
    # ... as outputs, so that results keep the constrained models' columns (hip_r, hip_r_dot)
    for i in lim_idx:
        n = parent.q_names[i]
        d_out[n], d_out[f"{n}_dot"] = q[i], qd[i]
        d_names += [n, f"{n}_dot"]
    pts = parent.points(q=q, p=p)
    pt_names = list(parent.points.name_out())

    # ... and with their Table A.1 bounds as path limits
    mq = ca.SX.sym("q", nq)
    m_expr = m_of_q(mq, p)
    lim_names = [parent.q_names[i] for i in lim_idx] + [f"{parent.q_names[i]}_dot" for i in lim_idx]
    limits = ca.vertcat(*[q[i] for i in lim_idx], *[qd[i] for i in lim_idx])
    lim_lo = np.r_[parent.q_lower[lim_idx], parent.qd_lower[lim_idx]]
    lim_hi = np.r_[parent.q_upper[lim_idx], parent.qd_upper[lim_idx]]
    lim_scale = np.r_[np.ones(len(lim_idx)), np.full(len(lim_idx), RATE_LIMIT_SCALE)]

    tag = name.replace("-", "_")
    fn = ca.Function
    args7 = [m, md, mdd, tau, lam0, s, p]
    names7 = ["q", "qd", "qdd", "tau", "lam", "s", "p"]
    empty = ca.SX(0, 1)
    m_default = np.asarray(
        fn("m_of_q", [mq, p], [m_expr])(parent.q_default, parent.p_default)
    ).ravel()
    jm = ca.jacobian(m_expr, mq)
    mqd, mqdd = ca.SX.sym("qd", nq), ca.SX.sym("qdd", nq)
    m_vel = ca.mtimes(jm, mqd)
    m_acc = ca.mtimes(jm, mqdd) + ca.jtimes(m_vel, mq, mqd)
    return replace(
        parent,
        name=name,
        q_names=list(m_names),
        c_names=[],
        q_lower=np.asarray(m_lower, float),
        q_upper=np.asarray(m_upper, float),
        qd_lower=np.asarray(md_lower, float),
        qd_upper=np.asarray(md_upper, float),
        q_default=m_default,
        residual=fn(f"{tag}_residual", args7, [res], names7, ["r"]),
        constraints=fn(f"{tag}_constraints", [m, p], [empty], ["q", "p"], ["phi"]),
        constraint_jacobian=fn(f"{tag}_phiq", [m, p], [ca.SX(0, nm)], ["q", "p"], ["phiq"]),
        constraint_velocity=fn(f"{tag}_phiv", [m, md, p], [empty], ["q", "qd", "p"], ["phi_v"]),
        constraint_acceleration=fn(
            f"{tag}_phia", [m, md, mdd, p], [empty], ["q", "qd", "qdd", "p"], ["phi_a"]
        ),
        mass_matrix=fn(f"{tag}_M", [m, p], [mass], ["q", "p"], ["M"]),
        bias=fn(f"{tag}_bias", [m, md, tau, s, p], [bias], ["q", "qd", "tau", "s", "p"], ["b"]),
        extra_ode=fn(
            f"{tag}_sdot",
            [m, md, s, p],
            [parent.extra_ode(q, qd, s, p)],
            ["q", "qd", "s", "p"],
            ["sdot"],
        ),
        **energy_functions(
            FunctionMaker(tag, {"q": m, "qd": md, "qdd": mdd, "tau": tau, "s": s, "p": p}),
            EnergyTerms(T, V, p_joint, p_ext, dEdt, theta, theta_dot, cap_pos, cap_neg),
        ),
        derived=fn(f"{tag}_derived", args7, [d_out[k] for k in d_names], names7, d_names),
        points=fn(f"{tag}_points", [m, p], [pts[k] for k in pt_names], ["q", "p"], pt_names),
        description={**parent.description, **(description or {})},
        parent=parent,
        lift=fn(
            f"{tag}_lift",
            [m, md, mdd, p],
            [q, qd, qdd],
            ["m", "md", "mdd", "p"],
            ["q", "qd", "qdd"],
        ),
        project=fn(
            f"{tag}_project",
            [mq, mqd, mqdd, p],
            [m_expr, m_vel, m_acc],
            ["q", "qd", "qdd", "p"],
            ["m", "md", "mdd"],
        ),
        limits=fn(f"{tag}_limits", [m, md, p], [limits], ["q", "qd", "p"], ["limits"]),
        limit_names=lim_names,
        limit_lower=lim_lo,
        limit_upper=lim_hi,
        limit_scale=lim_scale,
    )
