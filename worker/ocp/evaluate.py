"""Derived outputs on a solution: point-wise evaluation and scheme-consistent quadrature.

For problem builders' derived signals (crank torque, power, ...) and audits such as the
work-energy balance of issue 4, which must integrate with the same rule the transcription
used (trapezoidal or Simpson) or the audit itself creates a discretisation gap.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .interpolation import TRAPEZOIDAL
from .problem import OCP, FunctionSpec, _trace
from .result import Solution


def evaluate(ocp: OCP, result: Solution, phase: str, fun: FunctionSpec) -> np.ndarray:
    """fun(x, u, z, p[, d]) at every collocation point of `phase`: array (n_out, n_points).
    Data `d` are re-interpolated from the phase's `data` at the result's points."""
    ph = ocp.phase(phase)
    tr = result.phase(phase)
    args = [ca.SX.sym(n, k) for n, k in (("x", ph.nx), ("u", ph.nu), ("z", ph.nz))]
    args += [ca.SX.sym("p", ocp.np), ca.SX.sym("d", ph.nd)]
    F = ca.Function("derived", args, [_trace(fun, args, "derived")])
    n = len(tr.frame)
    X, U, Z = (
        tr.values(list(ph.states)),
        tr.values(list(ph.controls)),
        tr.values(list(ph.algebraics)),
    )
    X, U, Z = (M.reshape(k, n) for M, k in ((X, ph.nx), (U, ph.nu), (Z, ph.nz)))
    p = np.array([result.parameters[k] for k in ocp.parameters])
    if ph.nd:
        t, vals = (
            np.asarray(ph.data[0], float),
            np.asarray(ph.data[1], float).reshape(len(ph.data[0]), -1),
        )
        local = tr.frame["tau"].to_numpy() * tr.duration
        D = np.vstack([np.interp(local, t, vals[:, j]) for j in range(ph.nd)])
    else:
        D = np.zeros((0, n))
    return np.asarray(F.map(n)(X, U, Z, p, D))


def integrate_intervals(scheme: str, t: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Per-interval integrals of point values (n_out, n_points) with the scheme's own rule:
    trapezoidal on nodes, Simpson on node-midpoint-node. Returns (n_out, N)."""
    v = np.atleast_2d(values)
    if scheme == TRAPEZOIDAL:
        h = np.diff(t)
        return h * (v[:, :-1] + v[:, 1:]) / 2
    h = t[2::2] - t[0:-1:2]
    return h / 6 * (v[:, 0:-1:2] + 4 * v[:, 1::2] + v[:, 2::2])
