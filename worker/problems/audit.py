"""Derived outputs and the work-energy audit of a solved problem.

Work-energy audit (issue 4): for every collocation interval [t_k, t_k+1] of every
phase, with E = T + V of the model (kinetic + gravitational + tyre-spring energy) and
P = P_joint + P_ext (active + passive joint torques; crank load, tyre, damping, drag):

    gap_k = E(t_k+1) - E(t_k) - ∫ P dt

with the integral by the trapezoid rule on `n_fine` sub-steps of the scheme's own
interpolating polynomials (the ones the constraint checks use). In the exact solution every
gap is zero (constraint forces do no work when Φ_q q̇ = 0). A positive gap is energy the
discretisation created. The result is FLAGGED (audit["flagged"] = True) when

    sum_k max(gap_k, 0)  >  audit_rtol * ∫ (|P_joint| + |P_ext|) dt      (default 1 %)

i.e. when the energy created anywhere in the motion, summed without letting negative gaps
cancel it, exceeds 1 % of all the work the actuators and external forces did. A flagged
result must not be shown as optimal: its mesh is too coarse for the motion.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pandas as pd

from worker.ocp import Solution

from .phase import PhaseSpec, applied_torque_function


def _split(spec: PhaseSpec, W: np.ndarray):
    m = spec.model
    nq, nt, ns = m.n_q, m.n_tau, m.n_s
    nx = 2 * nq + nt + ns
    x, z = W[:nx], W[nx + nt :]
    return x[:nq], x[nq : 2 * nq], x[2 * nq : 2 * nq + nt], x[2 * nq + nt :], z[:nq], z[nq:]


def p_model(spec: PhaseSpec, p_ocp: np.ndarray) -> np.ndarray:
    ps = ca.SX.sym("p", len(p_ocp))
    return np.asarray(ca.Function("pm", [ps], [spec.p_map(ps)])(p_ocp)).ravel()


def _vector_names(model, name: str, n: int) -> list[str]:
    if n == 1:
        return [name]
    if n == model.n_tau:
        return [f"{name}_{t}" for t in model.tau_names]
    c_names = model.parent.c_names if model.parent is not None else model.c_names
    if n == len(c_names):
        return [f"{name}_{c}" for c in c_names]
    if n == 2:
        return [f"{name}_x", f"{name}_z"]
    return [f"{name}_{i}" for i in range(n)]


def derived_frame(spec: PhaseSpec, W: np.ndarray, p_ocp: np.ndarray, t: np.ndarray) -> pd.DataFrame:
    """All named outputs of `model.derived` at the given samples (one column per scalar)."""
    m = spec.model
    q, qd, tau, s, qdd, lam = _split(spec, W)
    pm = p_model(spec, p_ocp)
    n = W.shape[1]
    tau = np.asarray(applied_torque_function(spec).map(n)(q, qd, tau, pm))
    F = m.derived.map(n)
    out = F(q=q, qd=qd, qdd=qdd, tau=tau, lam=lam, s=s, p=pm)
    cols: dict[str, np.ndarray] = {"t": t}
    for name in m.derived.name_out():
        v = np.asarray(out[name]).reshape(-1, n)
        for cname, row in zip(_vector_names(m, name, v.shape[0]), v, strict=True):
            cols[cname] = row
    return pd.DataFrame(cols)


def energy_audit(
    result: Solution,
    specs: dict[str, PhaseSpec],
    audit_rtol: float = 0.01,
    n_fine: int = 10,
) -> dict:
    """Per-interval and total work-energy gaps (J) of an in-memory engine Solution."""
    if not result.can_sample:
        raise ValueError("energy_audit needs the in-memory Solution (interpolating polynomials)")
    p_ocp = np.array(list(result.parameters.values()), float)
    per_phase, total, positive, work_abs = {}, 0.0, 0.0, 0.0
    for name, spec in specs.items():
        traj = result.phases[name]
        m = spec.model
        mesh, T = traj.mesh, traj.duration
        N = len(mesh) - 1
        s = np.linspace(0.0, 1.0, n_fine + 1)
        tau = (mesh[:-1, None] + np.diff(mesh)[:, None] * s[None, :]).ravel()
        W, _ = result.sample(name, tau)
        q, qd, tq, sx, _, _ = _split(spec, W)
        pm = p_model(spec, p_ocp)
        n = W.shape[1]
        tq = applied_torque_function(spec).map(n)(q, qd, tq, pm)
        Tk, V = m.energy.map(n)(q, qd, pm)
        Pj, Pe = m.power.map(n)(q, qd, tq, sx, pm)
        E = (np.asarray(Tk) + np.asarray(V)).reshape(N, n_fine + 1)
        Pj = np.asarray(Pj).reshape(N, n_fine + 1)
        Pe = np.asarray(Pe).reshape(N, n_fine + 1)
        dt = (np.diff(mesh) * T)[:, None] / n_fine
        work = (0.5 * (Pj[:, 1:] + Pj[:, :-1] + Pe[:, 1:] + Pe[:, :-1]) * dt).sum(axis=1)
        absw = (0.5 * (np.abs(Pj[:, 1:]) + np.abs(Pj[:, :-1])) * dt).sum(axis=1) + (
            0.5 * (np.abs(Pe[:, 1:]) + np.abs(Pe[:, :-1])) * dt
        ).sum(axis=1)
        gap = (E[:, -1] - E[:, 0]) - work
        per_phase[name] = {
            "gap": gap.tolist(),
            "total_gap": float(gap.sum()),
            "positive_gap": float(np.maximum(gap, 0).sum()),
            "max_gap": float(gap.max(initial=0.0)),
            "work_abs": float(absw.sum()),
            "energy_change": float(E[-1, -1] - E[0, 0]),
            "work": float(work.sum()),
        }
        total += float(gap.sum())
        positive += float(np.maximum(gap, 0).sum())
        work_abs += float(absw.sum())
    threshold = audit_rtol * work_abs
    return {
        "total_gap": total,
        "positive_gap": positive,
        "work_abs": work_abs,
        "relative_positive_gap": positive / work_abs if work_abs > 0 else 0.0,
        "threshold": threshold,
        "audit_rtol": audit_rtol,
        "n_fine": n_fine,
        "flagged": bool(positive > threshold),
        "rule": "flagged: sum of positive interval gaps > audit_rtol * ∫(|P_joint|+|P_ext|)dt",
        "per_phase": per_phase,
    }


def loop_error(result: Solution, specs: dict[str, PhaseSpec], n_fine: int = 10) -> float:
    """Largest |φ| (m) of the interpolated solution on a fine sampling (all phases)."""
    p_ocp = np.array(list(result.parameters.values()), float)
    worst = 0.0
    for name, spec in specs.items():
        m = spec.model
        if m.n_c == 0 and m.parent is None:
            continue
        mesh = result.phases[name].mesh
        s = np.linspace(0.0, 1.0, n_fine + 1)
        tau = (mesh[:-1, None] + np.diff(mesh)[:, None] * s[None, :]).ravel()
        W, _ = result.sample(name, tau)
        q, pm, n = W[: m.n_q], p_model(spec, p_ocp), W.shape[1]
        if m.parent is not None:  # minimal coordinates: the parent's loops, lifted
            zero = np.zeros_like(q)
            q = np.asarray(m.lift.map(n)(q, zero, zero, pm)[0])
            m = m.parent
        phi = np.asarray(m.constraints.map(n)(q, pm))
        worst = max(worst, float(np.abs(phi).max()))
    return worst
