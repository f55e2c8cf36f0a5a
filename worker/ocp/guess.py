"""Initial guesses: from a time series, generated from bounds, or from an earlier solution."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from .carry import carried_multipliers
from .interpolation import interpolate
from .problem import OCP, Phase
from .transcription import Transcription


@dataclass
class PhaseGuess:
    """Time series for one phase. `t` is phase-local time (from 0); `values` maps any state,
    control or algebraic name to samples at `t`. Names left out are generated."""

    t: np.ndarray
    values: Mapping[str, np.ndarray]
    duration: float | None = None


@dataclass
class Guess:
    """Initial guess for a whole OCP. `lam_x`/`lam_g` (scaled NLP multipliers) are used only
    when they match the transcription size, i.e. warm start on the same mesh."""

    phases: dict[str, PhaseGuess] = field(default_factory=dict)
    p: Mapping[str, float] | np.ndarray | None = None
    lam_x: np.ndarray | None = None
    lam_g: np.ndarray | None = None
    # A stored NLP solution {signature, w, lam_x, lam_g} (scaled, as IPOPT returned it) of an
    # NLP with the same layout (transcription.nlp_signature): used as is, bounds clipped.
    nlp: dict | None = None
    # The scaled multipliers {nodes: breakpoints per phase, lam_x, lam_g} of the same OCP on a
    # mesh the new one refines: carried onto the new layout (worker/ocp/carry.py).
    coarser: dict | None = None
    # Exact continuous solution to sample (set by `from_solution`); takes precedence.
    sampler: object | None = None


def _mid_or_zero(lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
    both = np.isfinite(lb) & np.isfinite(ub)
    with np.errstate(invalid="ignore"):
        return np.where(both, 0.5 * (lb + ub), np.clip(0.0, lb, ub))


def generated_phase(ph: Phase, tau: np.ndarray) -> np.ndarray:
    """W (nw x npts): states linear from the middle of the x0 bounds to the middle of the xf
    bounds (0 when unbounded, clipped), controls and algebraics at the middle of their bounds."""
    x0 = _mid_or_zero(ph.x0lb, ph.x0ub)
    xf = _mid_or_zero(ph.xflb, ph.xfub)
    X = x0[:, None] + (xf - x0)[:, None] * tau[None, :]
    X = np.clip(X, ph.xlb[:, None], ph.xub[:, None])
    U = np.tile(_mid_or_zero(ph.ulb, ph.uub)[:, None], (1, len(tau)))
    Z = np.tile(_mid_or_zero(ph.zlb, ph.zub)[:, None], (1, len(tau)))
    return np.vstack([X, U, Z])


def initial_vector(tr: Transcription, guess: Guess | None) -> tuple[np.ndarray, dict]:
    """Scaled NLP start point and optional multipliers {lam_x0, lam_g0}."""
    guess = guess or Guess()
    stored = guess.nlp
    if stored is not None and stored.get("signature") == tr.signature:
        w0 = np.clip(np.asarray(stored["w"], float), tr.lbw, tr.ubw)
        return w0, {"lam_x0": stored["lam_x"], "lam_g0": stored["lam_g"]}
    ocp: OCP = tr.ocp
    if guess.p is None:
        p = ocp.p0
    elif isinstance(guess.p, Mapping):
        p = np.array([guess.p.get(n, v) for n, v in zip(ocp.parameters, ocp.p0, strict=True)])
    else:
        p = np.asarray(guess.p, float)
    phases = []
    for lay in tr.layouts:
        ph = lay.phase
        T = ph.duration_initial
        if guess.sampler is not None:
            W, T = guess.sampler(ph.name, lay.tau_points)
            W = consistent_algebraics(lay, W, p)
        else:
            W = generated_phase(ph, lay.tau_points)
            pg = guess.phases.get(ph.name)
            if pg is not None:
                T = pg.duration if pg.duration is not None else float(np.max(pg.t))
                tau_g = np.asarray(pg.t, float) / T
                names = [*ph.states, *ph.controls, *ph.algebraics]
                for name, vals in pg.values.items():
                    W[names.index(name)] = np.interp(lay.tau_points, tau_g, np.asarray(vals, float))
                if not ph.free_duration:
                    T = ph.duration_initial
        phases.append({"W": W, "T": T})
    w0 = tr.pack(phases, p)
    lam = {}
    if guess.lam_x is not None and len(guess.lam_x) == tr.n_w and len(guess.lam_g) == len(tr.lbg):
        lam = {"lam_x0": guess.lam_x, "lam_g0": guess.lam_g}
    elif guess.coarser is not None:
        c = guess.coarser
        lam = carried_multipliers(tr, c["nodes"], np.asarray(c["lam_x"]), np.asarray(c["lam_g"]))
    return w0, lam


def consistent_algebraics(lay, W: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Re-solve the algebraic variables of a solution sampled onto a new mesh from its states
    and controls (Phase.fun["z_consistent"]): interpolated q̈ and λ do not satisfy the
    dynamics at the new points (measured: scaled infeasibility 1.1 at the start of a 50 ->
    100 interval refinement of the ergometer). Values outside the z bounds are clipped."""
    ph = lay.phase
    fz = ph.fun.get("z_consistent")
    if fz is None:
        return W
    nx, nu = ph.nx, ph.nu
    X, U, Z = W[:nx], W[nx : nx + nu], W[nx + nu :]
    Znew = np.asarray(fz.map(W.shape[1])(X, U, Z, p, lay.data))
    if not np.all(np.isfinite(Znew)):
        return W
    Znew = np.clip(Znew, ph.zlb[:, None], ph.zub[:, None])
    return np.vstack([X, U, Znew])


def solution_sampler(tr: Transcription, phases: list[dict], derivs: list[np.ndarray]):
    """Sampler (phase name, tau) -> (W, T) using the scheme's own interpolating polynomials."""
    by_name = {
        lay.phase.name: (lay, sol, F)
        for lay, sol, F in zip(tr.layouts, phases, derivs, strict=True)
    }

    def sample(name: str, tau: np.ndarray):
        lay, sol, F = by_name[name]
        V = np.vstack([sol["U"], sol["Z"]])
        x, _, v = interpolate(tr.scheme, lay.tau_nodes, sol["T"], sol["X"], F, V, tau)
        return np.vstack([x, v]), sol["T"]

    return sample


def generated_guess(ocp: OCP, n_points: int = 51) -> Guess:
    """The generated guess as explicit time series (e.g. as a base for perturbations)."""
    g = Guess(p=dict(zip(ocp.parameters, ocp.p0, strict=True)))
    tau = np.linspace(0.0, 1.0, n_points)
    for ph in ocp.phases:
        W = generated_phase(ph, tau)
        T = ph.duration_initial
        names = [*ph.states, *ph.controls, *ph.algebraics]
        g.phases[ph.name] = PhaseGuess(
            t=tau * T, values=dict(zip(names, W, strict=True)), duration=T
        )
    return g
