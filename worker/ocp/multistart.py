"""Multi-start: the collocation NLPs of sprint problems have many local optima (issue 4)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from .guess import Guess, generated_guess
from .problem import OCP
from .result import Solution
from .solve import Solver

Perturbation = Callable[[Guess, np.random.Generator, int], Guess]


@dataclass
class MultiStartReport:
    objectives: np.ndarray  # per start (nan where IPOPT failed)
    success: np.ndarray
    parameters: dict[str, np.ndarray]  # per start
    initial_states: dict[str, np.ndarray]  # "phase.state" -> per start
    best: Solution | None
    results: list[Solution] = field(repr=False, default_factory=list)

    def spread(self) -> dict:
        """min / max / std over successful starts of the objective and each watched value."""

        def s(v: np.ndarray) -> dict:
            v = v[self.success]
            if v.size == 0:
                return {"min": np.nan, "max": np.nan, "std": np.nan}
            return {"min": float(v.min()), "max": float(v.max()), "std": float(v.std())}

        return {
            "objective": s(self.objectives),
            **{f"p.{k}": s(v) for k, v in self.parameters.items()},
            **{f"x0.{k}": s(v) for k, v in self.initial_states.items()},
            "n_success": int(self.success.sum()),
            "n_starts": int(len(self.success)),
        }


def multistart(
    ocp: OCP,
    n_starts: int,
    perturb: Perturbation,
    base_guess: Guess | None = None,
    seed: int = 0,
    watch_states: Sequence[tuple[str, str]] = (),
    minimize: bool = True,
    mesh: int | np.ndarray | dict = 20,
    **solver_kwargs,
) -> MultiStartReport:
    """Run `n_starts` solves from `perturb(base_guess, rng, i)`, all sharing one NLP built on
    `mesh` (`Solver`); watch_states lists (phase, state) whose chosen initial values are
    reported. solver_kwargs: scheme, options, callback, map_mode (as for `solve`)."""
    rng = np.random.default_rng(seed)
    base = base_guess or generated_guess(ocp)
    shared = Solver(ocp, **solver_kwargs)
    results = [shared.solve(mesh, perturb(base, rng, i)) for i in range(n_starts)]
    ok = np.array([r.success for r in results])
    obj = np.array([r.objective if r.success else np.nan for r in results])
    params = {n: np.array([r.parameters[n] for r in results]) for n in ocp.parameters}
    x0 = {
        f"{ph}.{st}": np.array([r.phases[ph].frame[st].iloc[0] for r in results])
        for ph, st in watch_states
    }
    best = None
    if ok.any():
        idx = np.flatnonzero(ok)
        best = results[idx[np.argmin(obj[idx]) if minimize else np.argmax(obj[idx])]]
    return MultiStartReport(obj, ok, params, x0, best, results)
