"""Generated initial guesses: the rising-cadence guess of issue 4.

Crank rate ω(t) = ω_f (1 - e^(-t/τ_c)) with τ_c = 1.5 s, rising from rest as the problems
do (a constant cadence contradicts their start at rest; ocp README, "Findings"), so
θ(t) = θ0 + ω_f (t - τ_c (1 - e^(-t/τ_c))), ω_f chosen to reach a target final crank angle.
The limbs follow the crank through a pose table over one revolution: for each crank angle the
closed-chain pose with the ankles held at a nominal angle (unique two-link inverse kinematics
per leg, hence periodic in the crank angle), q̇ = q'(θ) ω and q̈ = q''(θ) ω² + q'(θ) ω̇ by
periodic finite differences. Torques, torque rates and multipliers start at zero.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from worker.sim.multibody import MultibodyModel
from worker.sim.pose import project_pose, solve_pose

TAU_CADENCE = 1.5  # s, issue 4


def rising_cadence(t: np.ndarray, theta0: float, theta_f: float, tau_c: float = TAU_CADENCE):
    """(θ, ω, ω̇) of the rising-cadence guess reaching θ_f at t[-1]."""
    t = np.asarray(t, float)
    T = float(t[-1])
    w_f = (theta_f - theta0) / (T - tau_c * (1 - np.exp(-T / tau_c)))
    e = np.exp(-t / tau_c)
    return theta0 + w_f * (t - tau_c * (1 - e)), w_f * (1 - e), w_f * e / tau_c


def angle_at_cadence(theta0: float, omega_f: float, T: float, tau_c: float = TAU_CADENCE) -> float:
    """θ(T) of the rising-cadence profile whose rate tends to omega_f (inverse of the ω_f
    choice in `rising_cadence`)."""
    return float(theta0 + omega_f * (T - tau_c * (1 - np.exp(-T / tau_c))))


def pose_table(
    model: MultibodyModel,
    p: np.ndarray,
    crank_name: str,
    theta0: float,
    seed: np.ndarray,
    hold: Sequence[str],
    n: int = 72,
    hip_target: tuple[float, float] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Poses at n crank angles over one revolution from theta0 (coordinates in `hold` and the
    crank fixed). With `hip_target`, each pose comes from `solve_pose` pulling the right hip
    joint centre to the target (models with a free trunk), else from `project_pose`."""
    ic = model.q_names.index(crank_name)
    angles = theta0 + np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    qs = np.zeros((n, model.n_q))
    q = np.array(seed, float)
    for k, a in enumerate(angles):
        q[ic] = a
        if hip_target is None:
            q = project_pose(model, q, p, fixed=[crank_name, *hold])
        else:
            q = solve_pose(
                model, p, q, fixed=[crank_name, *hold], point_targets={"hip_r": hip_target}
            )
        qs[k] = q
    return angles, qs


def follow_crank(
    angles: np.ndarray,
    qs: np.ndarray,
    ic: int,
    theta: np.ndarray,
    omega: np.ndarray,
    omega_dot: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q, q̇, q̈ (n_t x n_q) along a crank trajectory from a periodic pose table."""
    n = len(angles)
    d = angles[1] - angles[0]
    dq = (np.roll(qs, -1, 0) - np.roll(qs, 1, 0)) / (2 * d)
    ddq = (np.roll(qs, -1, 0) - 2 * qs + np.roll(qs, 1, 0)) / d**2
    phase = np.mod(theta - angles[0], 2 * np.pi) / d
    k0 = np.floor(phase).astype(int) % n
    k1 = (k0 + 1) % n
    w = (phase - np.floor(phase))[:, None]

    def lerp(a):
        return a[k0] * (1 - w) + a[k1] * w

    q, q1, q2 = lerp(qs), lerp(dq), lerp(ddq)
    qd = q1 * omega[:, None]
    qdd = q2 * (omega**2)[:, None] + q1 * omega_dot[:, None]
    q[:, ic], qd[:, ic], qdd[:, ic] = theta, omega, omega_dot
    return q, qd, qdd


def inverse_dynamics(
    model: MultibodyModel,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    s: np.ndarray | None,
    p: np.ndarray,
    tau_scale: float = 100.0,
    lam_scale: float = 1000.0,
    ridge: float = 1e-4,
) -> tuple[np.ndarray, np.ndarray]:
    """(τ, λ) per sample (rows) that best satisfy the residual for the given motion. The
    residual is linear in (τ, λ); each sample is a ridge-regularised least-squares problem in
    the scaled unknowns (τ/tau_scale, λ/lam_scale), which is the weighted minimum-norm exact
    solution when the motion is consistent (ergometer) and stays bounded when it is not
    (track: the guess has no tyre slip, so nothing can accelerate the bicycle). The torques
    are then clipped to the capacity at that state."""
    import casadi as ca

    nq, nt, nc, ns = model.n_q, model.n_tau, model.n_c, model.n_s
    sq, sqd, sqdd = ca.SX.sym("q", nq), ca.SX.sym("qd", nq), ca.SX.sym("qdd", nq)
    st, sl = ca.SX.sym("t", nt), ca.SX.sym("l", nc)
    ss, sp = ca.SX.sym("s", ns), ca.SX.sym("p", len(p))
    r = model.residual(sq, sqd, sqdd, st, sl, ss, sp)
    y = ca.vertcat(st, sl)
    A = ca.jacobian(r, y)
    r0 = ca.substitute(r, y, ca.SX.zeros(nt + nc))
    cp, cn = model.torque_capacity(sq, sqd, sp)
    F = ca.Function("id", [sq, sqd, sqdd, ss, sp], [A, r0, cp, cn])
    n = q.shape[0]
    tau, lam = np.zeros((n, nt)), np.zeros((n, nc))
    w = np.concatenate([np.full(nt, tau_scale), np.full(nc, lam_scale)])
    reg = np.sqrt(ridge) * np.eye(nt + nc) * tau_scale
    s = np.zeros((n, ns)) if s is None else s
    for k in range(n):
        Ak, rk, cpk, cnk = (np.asarray(v) for v in F(q[k], qd[k], qdd[k], s[k], p))
        Aw = np.vstack([Ak * w[None, :], reg])
        rhs = np.concatenate([-rk.ravel(), np.zeros(nt + nc)])
        yk = w * np.linalg.lstsq(Aw, rhs, rcond=None)[0]
        tau[k] = np.clip(yk[:nt], -cnk.ravel(), cpk.ravel())
        lam[k] = yk[nt:]
    return tau, lam


def project_guess(model: MultibodyModel, values: dict, p: np.ndarray) -> dict:
    """Guess values of a minimal-coordinate model (worker.sim.reduced) from values named after
    its parent's coordinates: m, ṁ, m̈ by the model's `project`; torques and extra states
    (tyre slips) carried over, multipliers dropped (the reduced model has none)."""
    parent = model.parent
    if parent is None:
        return values
    cols = [
        np.vstack([values[f"{n}{suffix}"] for n in parent.q_names])
        for suffix in ("", "_dot", "_ddot")
    ]
    m, md, mdd = (np.asarray(v) for v in model.project.map(cols[0].shape[1])(*cols, p))
    own = {f"{n}{x}" for n in parent.q_names for x in ("", "_dot", "_ddot")}
    own |= {f"lam_{c}" for c in parent.c_names}
    out = {k: v for k, v in values.items() if k not in own}  # torques, extra states
    for i, n in enumerate(model.q_names):
        out[n], out[f"{n}_dot"], out[f"{n}_ddot"] = m[i], md[i], mdd[i]
    return out


def motion_values(model: MultibodyModel, t, q, qd, qdd, tau=None, lam=None) -> dict:
    """Guess time series by variable name from sampled motion (rows = samples)."""
    v = {}
    for i, n in enumerate(model.q_names):
        v[n], v[f"{n}_dot"], v[f"{n}_ddot"] = q[:, i], qd[:, i], qdd[:, i]
    if tau is not None:
        dtau = np.gradient(tau, t, axis=0)
        for i, n in enumerate(model.tau_names):
            v[f"tau_{n}"], v[f"dtau_{n}"] = tau[:, i], dtau[:, i]
    if lam is not None:
        for i, n in enumerate(model.c_names):
            v[f"lam_{n}"] = lam[:, i]
    return v
