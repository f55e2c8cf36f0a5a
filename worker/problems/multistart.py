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

from .entry import PROBLEMS, settings_for
from .runner import run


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
    problem = PROBLEMS[kind]
    models = problem.models(base)
    # the fixed-hip ergometer's hip joint centre is free: its guess is perturbed too
    free_hip = kind == "ergometer-predictive" and "hip_x" in models.p_names
    hip = (base.guess_hip_offset or (0.0, 0.0)) if free_hip else None
    rng = np.random.default_rng(seed)
    starts = []
    for i in range(n_starts):
        s = settings_for(kind, base.to_dict())
        s.guess_crank0 = float(base.guess_crank0 + rng.uniform(-crank_spread, crank_spread))
        if kind == "ergometer-predictive":
            d = rng.uniform(-hip_spread, hip_spread, 2) if i > 0 else np.zeros(2)
            if hip is not None:
                s.guess_hip_offset = (hip[0] + float(d[0]), hip[1] + float(d[1]))
        if i == 0:
            s.guess_crank0 = base.guess_crank0  # the unperturbed start is always included
        pr = run(problem, s, progress, models)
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
