"""Turn a `worker.sim` model into an engine `Phase` (semi-explicit DAE, Table A.1 bounds).

Layout of one phase (see `worker.sim.dae`):
    x = [q, q̇, τ, s]   u = τ̇   z = [q̈, λ]

Torque model (`PhaseSpec.torque_model`):
- "prescaled" (the thesis's own, Figs. 4.5/4.12/5.16: "T_pre, the pre-scaled torque
  (i.e. before scaling based on joint angle and angular velocity)" and "T_s, the scaled
  torque"): the state τ is T_pre, bounded by the isometric maxima [-C1_ext, C1_flex] with the
  activation rate bound on τ̇; the torque applied to the joint is
      T_s = pos(τ) · cap_flex(θ, θ̇)/C1_flex - neg(τ) · cap_ext(θ, θ̇)/C1_ext
  (eq. 3.8/3.9 factors; pos/neg smooth positive parts of width TAU_WIDTH, pos - neg = τ
  exactly, so away from τ = 0 this is the exact sign selection). The capacity enters as a
  factor, not as 2 n_tau nonlinear inequalities per point. The activation rate bound then
  limits T_pre, so at high joint speed (capacity factor << 1) a flexion-extension switch
  takes as long as at rest. With our assumed ACTIVATION_TIME (the thesis gives no number)
  that costs the ergometer predictive problem much of its final crank angle (ocp README,
  "Findings"), so it is not the default until the thesis's rate bounds are known.
- "capacity" (default): τ is the applied torque itself, bounded by |τ| <= max C1 and by the
  two smooth path constraints -cap_ext(θ, θ̇) <= τ <= cap_flex(θ, θ̇). Same set of admissible applied
  torques at each instant; the activation rate bound then acts on T_s instead of T_pre.
    g = [residual (N m, scaled by RESIDUAL_SCALE);
         Φ_q q̈ + Φ̇_q q̇ + 2α Φ_q q̇ + α² φ (m/s², ACC_SCALE)]   (Baumgarte-stabilised)
    h = [φ(q) within ±LOOP_TOL (5e-5 m = 0.05 mm, issue 4);
         τ - cap_pos <= 0 and -τ - cap_neg <= 0 (torque capacity, Sec. 3.4);
         problem-specific extras (e.g. the hip path constraint of the standing start)]
The plain acceleration constraint (index 1) is exact in continuous time, but its discrete
solution drifts off φ = 0: Hermite-Simpson's chord error on the pedal circle is systematic and
accumulates over the crank revolutions beyond the ±0.05 mm band, which the NLP then cannot
meet (ocp README, "Findings"). Baumgarte terms (α = BAUMGARTE_ALPHA) leave the exact solution
unchanged (φ ≡ 0, Φ_q q̇ ≡ 0 solve the stabilised equation) and turn the accumulated drift into
a bounded error ~ (per-step error / h) / α. The velocity-level invariant is not imposed
separately: every problem here starts from rest (q̇ = 0) or from a state linked to a phase
that satisfied it.

Model parameters are an affine function of the OCP's static parameters (`p_map`), so one OCP
parameter vector can serve two models (standing start: gate and track).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, get_args

import casadi as ca
import numpy as np

from worker.ocp import Phase
from worker.sim.dae import semi_explicit_dae
from worker.sim.limits import CRANK_RATE_BOUNDS
from worker.sim.multibody import MultibodyModel
from worker.sim.names import ARM_JOINTS, LEG_JOINTS
from worker.sim.smoothing import neg, pos

from .contract.problems import BAUMGARTE_ALPHA, TorqueModel
from .contract.solver import LOOP_TOL

RESIDUAL_SCALE = 100.0  # N m, typical generalised force
ACC_SCALE = 10.0  # m/s², typical pedal acceleration
QDD_SCALE = 50.0  # rad/s², scale of q̈ variables
LAM_SCALE = 500.0  # N, scale of pedal constraint forces
CAPACITY_SCALE = 100.0  # N m


@dataclass
class PhaseSpec:
    """What distinguishes one use of a model: bounds overrides and extra path terms."""

    name: str
    model: MultibodyModel
    duration: float
    p_map: Callable[[ca.SX], ca.SX]  # OCP parameter vector -> model parameter vector
    q_bounds: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    x0_bounds: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    xf_bounds: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    # extra path constraints: (name, fun(q, qd, p_model) -> SX scalar, lb, ub, scale)
    extra_path: Sequence[tuple[str, Callable, float, float, float]] = ()
    lagrange: Callable | None = None  # (x, u, z, p_ocp, d) -> scalar
    mayer: Callable | None = None  # (x0, xf, T, p_ocp) -> scalar
    data_names: Sequence[str] = ()
    data: tuple | None = None
    baumgarte: float = BAUMGARTE_ALPHA
    # width (rad/s) of the concentric/eccentric blend of the torque capacity; None = the
    # model's own (active_torque.OMEGA_EPS)
    capacity_eps: float | None = None
    loop_tol: float = LOOP_TOL
    torque_model: str = "capacity"  # or "prescaled" (module docstring)


def torque_bound(model: MultibodyModel) -> np.ndarray:
    """|τ| bound per joint: the larger isometric maximum (capacity is the real limit)."""
    return np.array([max(a.c1_pos, a.c1_neg) for a in model.actuators], float)


def capacity(model: MultibodyModel, q, qd, p, eps: float | None):
    """(cap_pos, cap_neg) of all joints, optionally with a wider velocity blend."""
    if eps is None:
        return model.torque_capacity(q, qd, p)
    th, thd = model.joint_angles(q, p), model.joint_velocities(q, qd, p)
    acts = model.actuators
    cp = ca.vertcat(*[a.capacity_pos(th[i], thd[i], eps) for i, a in enumerate(acts)])
    cn = ca.vertcat(*[a.capacity_neg(th[i], thd[i], eps) for i, a in enumerate(acts)])
    return cp, cn


TORQUE_MODELS = get_args(TorqueModel)
TAU_WIDTH = 2.0  # N m, smooth sign split of T_pre (as active_torque.TAU_WIDTH)


def applied_torque(spec: PhaseSpec, q, qd, tau, pm):
    """Torque applied at the joints (T_s) from the torque state (module docstring)."""
    if spec.torque_model == "capacity":
        return tau
    if spec.torque_model != "prescaled":
        raise ValueError(f"torque_model must be one of {TORQUE_MODELS}")
    m = spec.model
    cp, cn = capacity(m, q, qd, pm, spec.capacity_eps)
    c1p = ca.DM([a.c1_pos for a in m.actuators])
    c1n = ca.DM([a.c1_neg for a in m.actuators])
    return pos(tau, TAU_WIDTH) * cp / c1p - neg(tau, TAU_WIDTH) * cn / c1n


def applied_torque_function(spec: PhaseSpec) -> ca.Function:
    """(q, qd, tau, p_model) -> T_s as a CasADi Function (numeric post-processing)."""
    m = spec.model
    q, qd = ca.SX.sym("q", m.n_q), ca.SX.sym("qd", m.n_q)
    tau, pm = ca.SX.sym("tau", m.n_tau), ca.SX.sym("p", len(m.p_default))
    return ca.Function("applied_torque", [q, qd, tau, pm], [applied_torque(spec, q, qd, tau, pm)])


def names(model: MultibodyModel) -> tuple[list[str], list[str], list[str]]:
    dae = semi_explicit_dae(model)
    return dae.x_names, [f"dtau_{n}" for n in model.tau_names], dae.z_names


def state_bounds(
    model: MultibodyModel,
    q_over: Mapping[str, tuple[float, float]],
    torque_model: str = "capacity",
) -> dict:
    b: dict[str, tuple[float, float]] = {}
    for i, n in enumerate(model.q_names):
        b[n] = tuple(q_over.get(n, (model.q_lower[i], model.q_upper[i])))
        b[f"{n}_dot"] = tuple(q_over.get(f"{n}_dot", (model.qd_lower[i], model.qd_upper[i])))
    if torque_model == "prescaled":  # T_pre within the isometric maxima (Sec. 3.4.1)
        for n, a in zip(model.tau_names, model.actuators, strict=True):
            b[f"tau_{n}"] = (-a.c1_neg, a.c1_pos)
    else:
        for n, t in zip(model.tau_names, torque_bound(model), strict=True):
            b[f"tau_{n}"] = (-t, t)
    for i, n in enumerate(model.s_names):
        b[n] = (model.s_lower[i], model.s_upper[i])
    return b


def rate_bounds(settings: Any) -> dict[str, tuple[float, float]]:
    """`q_bounds` overrides of the crank and joint angular velocities from the settings
    (crank_rate_max, joint_rate_max; Table A.1 by default), by coordinate rate name: states
    of the joint-coordinate models, limit rows of the minimal-coordinate ones (same names).
    Names a model does not have are not used."""
    out = {"crank_dot": (CRANK_RATE_BOUNDS[0], float(settings.crank_rate_max))}
    rates = settings.joint_rate_max
    for joint in LEG_JOINTS:
        v = float(getattr(rates, joint))
        out.update({f"{joint}_{side}_dot": (-v, v) for side in ("r", "l")})
    for joint in ARM_JOINTS:  # the lumped arm pair (Sec. 3.3): no side
        v = float(getattr(rates, joint))
        out[f"{joint}_dot"] = (-v, v)
    return out


def limit_bounds(
    model: MultibodyModel, q_over: Mapping[str, tuple[float, float]]
) -> tuple[list[float], list[float]]:
    """Bounds of a minimal-coordinate model's limit rows (the parent's coordinates and
    rates, worker.sim.reduced); `q_bounds` overrides apply to them by name as to states."""
    lo, hi = [], []
    for n, a, b in zip(model.limit_names, model.limit_lower, model.limit_upper, strict=True):
        a, b = q_over.get(n, (a, b))
        lo.append(float(a))
        hi.append(float(b))
    return lo, hi


def build_phase(spec: PhaseSpec) -> Phase:
    m = spec.model
    nq, nt, nc = m.n_q, m.n_tau, m.n_c
    x_names, u_names, z_names = names(m)

    def split(x, z):
        q, qd = x[:nq], x[nq : 2 * nq]
        tau, s = x[2 * nq : 2 * nq + nt], x[2 * nq + nt :]
        return q, qd, tau, s, z[:nq], z[nq:]

    def dynamics(x, u, z, p):
        q, qd, tau, s, qdd, lam = split(x, z)
        return ca.vertcat(qd, qdd, u, m.extra_ode(q, qd, s, spec.p_map(p)))

    def algebraic(x, u, z, p):
        q, qd, tau, s, qdd, lam = split(x, z)
        pm = spec.p_map(p)
        a = spec.baumgarte
        acc = (
            m.constraint_acceleration(q, qd, qdd, pm)
            + 2 * a * m.constraint_velocity(q, qd, pm)
            + a**2 * m.constraints(q, pm)
        )
        t_s = applied_torque(spec, q, qd, tau, pm)
        return ca.vertcat(m.residual(q, qd, qdd, t_s, lam, s, pm), acc)

    cap_rows = spec.torque_model == "capacity"
    n_cap = 2 * nt if cap_rows else 0

    def path(x, u, z, p):
        q, qd, tau, s, qdd, lam = split(x, z)
        pm = spec.p_map(p)
        cap = []
        if cap_rows:
            cp, cn = capacity(m, q, qd, pm, spec.capacity_eps)
            cap = [tau - cp, -tau - cn]
        extra = [f(q, qd, pm) for _, f, _, _, _ in spec.extra_path]
        lim = [m.limits(q, qd, pm)] if n_lim else []
        return ca.vertcat(m.constraints(q, pm), *cap, *extra, *lim)

    n_extra = len(spec.extra_path)
    n_lim = len(m.limit_names)
    lim_lb, lim_ub = limit_bounds(m, spec.q_bounds)
    tol = spec.loop_tol
    h_lb = [-tol] * nc + [-np.inf] * n_cap + [e[2] for e in spec.extra_path] + lim_lb
    h_ub = [tol] * nc + [0.0] * n_cap + [e[3] for e in spec.extra_path] + lim_ub
    h_scale = (
        [tol] * nc
        + [CAPACITY_SCALE] * n_cap
        + [e[4] for e in spec.extra_path]
        + list(m.limit_scale)
    )
    assert len(h_lb) == nc + n_cap + n_extra + n_lim
    h_names = (
        [f"loop_{c}" for c in m.c_names]
        + ([f"capacity_pos_{n}" for n in m.tau_names] if cap_rows else [])
        + ([f"capacity_neg_{n}" for n in m.tau_names] if cap_rows else [])
        + [e[0] for e in spec.extra_path]
        + list(m.limit_names)
    )
    xb = state_bounds(m, spec.q_bounds, spec.torque_model)
    # scales from the model's own bounds: a rate bound moved by the settings (rate_bounds)
    # keeps the NLP's layout, so a neighbour's solution still warm-starts it (store.py)
    own = state_bounds(m, {}, spec.torque_model)
    x_scale = {k: max(abs(lo), abs(hi), 1e-3) for k, (lo, hi) in own.items()}
    for n in m.q_names:  # angles: scale ~1 rad rather than the (wide) bound magnitude
        lo, hi = xb[n]
        x_scale[n] = max(1.0, min(abs(lo), abs(hi), 0.5 * (hi - lo)))
    u_b = {n: (-r, r) for n, r in zip(u_names, m.tau_rate_max, strict=True)}
    z_scale = [QDD_SCALE] * nq + [LAM_SCALE] * nc
    return Phase(
        name=spec.name,
        states=x_names,
        controls=u_names,
        algebraics=z_names,
        dynamics=dynamics,
        algebraic=algebraic,
        algebraic_scale=[RESIDUAL_SCALE] * nq + [ACC_SCALE] * nc,
        path=path,
        path_bounds=(h_lb, h_ub),
        path_names=h_names,
        path_scale=h_scale,
        lagrange=spec.lagrange,
        mayer=spec.mayer,
        duration=float(spec.duration),
        x_bounds=xb,
        u_bounds=u_b,
        x0_bounds=dict(spec.x0_bounds),
        xf_bounds=dict(spec.xf_bounds),
        x_scale=x_scale,
        z_scale=z_scale,
        data_names=list(spec.data_names),
        data=spec.data,
    )


def prescale_guess_torques(values: dict, spec: PhaseSpec, p_model: np.ndarray, t) -> None:
    """Turn guessed *applied* torques (inverse dynamics) into the torque state of `spec` in
    place: T_pre = T_s / (cap/C1) of the group the sign selects, within the isometric bounds.
    No-op for the "capacity" model or when the guess has no torques."""
    m = spec.model
    keys = [f"tau_{n}" for n in m.tau_names]
    if spec.torque_model == "capacity" or not all(k in values for k in keys):
        return
    q = np.column_stack([values[n] for n in m.q_names])
    qd = np.column_stack([values[f"{n}_dot"] for n in m.q_names])
    tau = np.column_stack([values[k] for k in keys])
    sq, sqd, sp = ca.SX.sym("q", m.n_q), ca.SX.sym("qd", m.n_q), ca.SX.sym("p", len(p_model))
    cp, cn = capacity(m, sq, sqd, sp, spec.capacity_eps)
    F = ca.Function("cap", [sq, sqd, sp], [cp, cn]).map(len(q))
    cpv, cnv = (np.asarray(v).T for v in F(q.T, qd.T, p_model))
    c1p = np.array([a.c1_pos for a in m.actuators])
    c1n = np.array([a.c1_neg for a in m.actuators])
    fp, fn = np.maximum(cpv / c1p, 1e-3), np.maximum(cnv / c1n, 1e-3)
    pre = np.clip(np.where(tau >= 0, tau / fp, tau / fn), -c1n, c1p)
    dpre = np.gradient(pre, np.asarray(t, float), axis=0)
    for i, k in enumerate(keys):
        values[k] = pre[:, i]
        values[f"d{k}"] = dpre[:, i]
