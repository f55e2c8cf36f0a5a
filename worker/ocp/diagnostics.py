"""Accuracy of a collocation solution between the nodes (fine sampling)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .interpolation import interpolate
from .transcription import PhaseLayout, Transcription


def point_values(
    lay: PhaseLayout, X, U, Z, p, D
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Numeric f, g, h, L at many points at once (columns), via the mapped point function."""
    n = X.shape[1]
    F = lay.phase.fun["point"].map(n)
    f, g, h, L = F(X, U, Z, p, D)
    return np.asarray(f), np.asarray(g), np.asarray(h), np.asarray(L)


@dataclass
class PhaseAccuracy:
    name: str
    defect: np.ndarray  # per interval: h * max|xdot_poly - f| / (1 + max|x|), dimensionless
    path_violation: np.ndarray  # per interval: max distance outside [lb, ub], user units
    algebraic: np.ndarray  # per interval: max |g| (user units)


def assess(
    tr: Transcription, phases: list[dict], p: np.ndarray, n_check: int = 8
) -> list[PhaseAccuracy]:
    """Evaluate dynamics defect, path-constraint violation and algebraic residual of the
    interpolated solution at `n_check` interior points of every interval plus all points."""
    out = []
    s = np.linspace(0.0, 1.0, n_check + 2)[1:-1]
    for lay, sol in zip(tr.layouts, phases, strict=True):
        ph = lay.phase
        F, _, _, _ = point_values(lay, sol["X"], sol["U"], sol["Z"], p, lay.data)
        N = lay.n_intervals
        tau0, dtau = lay.tau_nodes[:-1], np.diff(lay.tau_nodes)
        tau = (tau0[:, None] + dtau[:, None] * s[None, :]).ravel()
        V = np.vstack([sol["U"], sol["Z"]])
        x, xd, v = interpolate(tr.scheme, lay.tau_nodes, sol["T"], sol["X"], F, V, tau)
        u, z = v[: ph.nu], v[ph.nu :]
        D = _data(lay, tau)
        f, g, h, _ = point_values(lay, x, u, z, p, D)
        xmag = 1.0 + np.max(np.abs(sol["X"]), axis=1, initial=0.0)
        hk = np.repeat(dtau * sol["T"], n_check)
        err = (np.abs(xd - f) / xmag[:, None]).max(axis=0, initial=0.0) * hk
        defect = err.reshape(N, n_check).max(axis=1)
        # Include the collocation points themselves in the path/algebraic check.
        _, gp, hp, _ = point_values(lay, sol["X"], sol["U"], sol["Z"], p, lay.data)
        viol_s = _violation(h, ph.h_lb, ph.h_ub).reshape(N, n_check).max(axis=1, initial=0.0)
        viol_p = _per_interval(tr.scheme, _violation(hp, ph.h_lb, ph.h_ub), N)
        alg_s = (np.abs(g).max(axis=0, initial=0.0)).reshape(N, n_check).max(axis=1)
        alg_p = _per_interval(tr.scheme, np.abs(gp).max(axis=0, initial=0.0), N)
        out.append(
            PhaseAccuracy(ph.name, defect, np.maximum(viol_s, viol_p), np.maximum(alg_s, alg_p))
        )
    return out


def _data(lay: PhaseLayout, tau: np.ndarray) -> np.ndarray:
    if lay.phase.nd == 0:
        return np.zeros((0, len(tau)))
    return np.vstack([np.interp(tau, lay.tau_points, row) for row in lay.data])


def _violation(h: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
    if h.shape[0] == 0:
        return np.zeros(h.shape[1])
    return np.maximum(np.maximum(lb[:, None] - h, h - ub[:, None]), 0.0).max(axis=0)


def _per_interval(scheme: str, vals: np.ndarray, N: int) -> np.ndarray:
    """Max over each interval's own points (left node [, midpoint], right node)."""
    step = 1 if scheme == "trapezoidal" else 2
    idx = np.arange(N) * step
    win = np.stack([vals[idx + j] for j in range(step + 1)])
    return win.max(axis=0)


__all__ = ["PhaseAccuracy", "assess", "point_values"]
