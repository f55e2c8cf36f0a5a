"""Multi-start over perturbed initial guesses (issue 4: the problems have many local optima).

Each start re-generates the rising-cadence guess from a perturbed initial crank angle
(uniform ± crank_spread rad around the settings' guess) and, for the ergometer, a perturbed
hip position (± hip_spread m; the guess pose follows from crank angle and hip position),
then solves with the problem's own mesh continuation. Reported: objective and chosen initial
crank angle per start and their spread over the successful, unflagged starts.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .entry import KINDS, settings_for


def _spread(v: np.ndarray) -> dict:
    if v.size == 0:
        return {"min": None, "max": None, "mean": None, "std": None}
    return {
        "min": float(v.min()),
        "max": float(v.max()),
        "mean": float(v.mean()),
        "std": float(v.std()),
    }


def problem_multistart(
    kind: str,
    settings: dict,
    n_starts: int = 4,
    seed: int = 0,
    crank_spread: float = 0.5,
    hip_spread: float = 0.03,
    progress: Callable[[dict], None] | None = None,
) -> dict:
    base = settings_for(kind, settings)
    run = KINDS[kind][1]
    rng = np.random.default_rng(seed)
    starts = []
    for i in range(n_starts):
        s = settings_for(kind, base.to_dict())
        s.guess_crank0 = float(base.guess_crank0 + rng.uniform(-crank_spread, crank_spread))
        if kind == "ergometer-predictive":
            from worker.sim import build_model

            m = build_model(s.model, s.make_athlete(), s.make_bicycle())
            hx, hz = base.guess_hip or (float(m.p_default[0]), float(m.p_default[1]))
            d = rng.uniform(-hip_spread, hip_spread, 2) if i > 0 else np.zeros(2)
            s.guess_hip = (hx + float(d[0]), hz + float(d[1]))
        if i == 0:
            s.guess_crank0 = base.guess_crank0  # the unperturbed start is always included
        pr = run(s, progress)
        sm = pr.summary
        starts.append(
            {
                "guess_crank0_deg": float(np.degrees(s.guess_crank0)),
                "objective": float(sm["objective"]),
                "initial_crank_angle_deg": float(sm["initial_crank_angle_deg"]),
                "success": bool(sm["success"]),
                "flagged": bool(sm["audit_flagged"]),
                "iterations_total": int(sm["iterations_total"]),
                "t_total": float(sm["t_total"]),
            }
        )
    ok = [r for r in starts if r["success"] and not r["flagged"]]
    obj = np.array([r["objective"] for r in ok])
    c0 = np.array([r["initial_crank_angle_deg"] for r in ok])
    best = int(np.argmin([r["objective"] if r in ok else np.inf for r in starts]))
    return {
        "kind": kind,
        "n_starts": n_starts,
        "n_ok": len(ok),
        "starts": starts,
        "objective": _spread(obj),
        "initial_crank_angle_deg": _spread(c0),
        "best_start": best,
    }
