"""Handlers: one function per job kind, `(settings, progress, out_dir) -> summary dict`.

A handler raises any exception to fail the job (its text becomes the job's error) and lets
`Cancelled` (raised by `progress` after a cancel request) propagate. The kinds and their
settings are the contract's (worker/problems/contract).
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from worker.ocp.ipopt import Cancelled, IterationCallback, IterationInfo
from worker.problems.contract import JOB_KINDS, SIMULATIONS, SWEEP, NlpDemoSettings

Progress = Callable[[dict[str, Any]], None]
Handler = Callable[[dict[str, Any], Progress, Path], dict[str, Any]]


class JobFailed(RuntimeError):
    """A job ended without a usable answer; the message says why (e.g. the solver's status)."""


def nlp_demo(raw: dict[str, Any], progress: Progress, out_dir: Path) -> dict[str, Any]:
    """Chained Rosenbrock: min Σ (1-x_i)^2 + 100 (x_{i+1}-x_i^2)^2, optimum at all ones."""
    s = NlpDemoSettings.model_validate(raw)
    x = ca.MX.sym("x", s.size)
    f = ca.sum1((1 - x[:-1]) ** 2 + 100 * (x[1:] - x[:-1] ** 2) ** 2)

    def report(info: IterationInfo) -> None:
        progress(
            {
                "stage": "solving",
                "iteration": info.iteration,
                "objective": info.objective,
                "inf_pr": info.inf_pr,
                "percent": min(99.0, 100.0 * info.iteration / s.max_iter),
            }
        )

    reporter = IterationCallback(s.size, 0, report, mesh_index=0, n_int=0, f_scale=1.0)
    solver = ca.nlpsol(
        "rosenbrock",
        "ipopt",
        {"x": x, "f": f},
        {
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.sb": "yes",
            "ipopt.max_iter": s.max_iter,
            "iteration_callback": reporter,
        },
    )
    reporter.solver = solver
    sol = solver(x0=np.resize([s.x0, s.y0], s.size))
    if reporter.error is not None:  # e.g. the job's lease was lost
        raise reporter.error
    if reporter.cancelled:
        raise Cancelled("cancelled by request")
    stats = solver.stats()
    if not stats["success"]:
        raise JobFailed(
            f"IPOPT did not converge: {stats['return_status']} after {stats['iter_count']} "
            "iterations"
        )
    xs = sol["x"].full().ravel()
    progress({"stage": "done", "iteration": int(stats["iter_count"]), "percent": 100})
    return {
        "x": [float(v) for v in xs[:10]],
        "max_abs_error": float(np.max(np.abs(xs - 1.0))),
        "objective": float(sol["f"]),
        "iterations": int(stats["iter_count"]),
        "status": stats["return_status"],
    }


def problem_handler(kind: str) -> Handler:
    """The thesis simulations (worker/problems): result saved as Parquet + JSON in out_dir;
    store_dir: the team's solution store (worker/problems/store.py)."""

    def handle(
        raw: dict[str, Any], progress: Progress, out_dir: Path, store_dir: Path | None = None
    ) -> dict[str, Any]:
        from worker.problems.entry import run_problem

        if out_dir.exists():  # a previous, interrupted attempt of this job
            shutil.rmtree(out_dir)
        out_dir.mkdir(parents=True)

        def report(info: dict[str, Any]) -> None:
            progress({"stage": "solving", **info})

        summary = run_problem(kind, raw, report, out_dir, store_dir)
        if not summary.get("success"):
            raise JobFailed(
                f"the solver did not converge: {summary.get('status')} after "
                f"{summary.get('iterations_total')} iterations (partial result kept in "
                f"{out_dir.name}/ for inspection)"
            )
        progress({"stage": "done", "percent": 100})
        return summary

    handle.__name__ = kind.replace("-", "_")
    return handle


HANDLERS: dict[str, Handler] = {
    "nlp-demo": nlp_demo,
    **{kind: problem_handler(kind) for kind in SIMULATIONS},
}

# a sweep runs as its grid points' jobs
assert set(HANDLERS) | {SWEEP} == set(JOB_KINDS), "worker handlers and job kinds must match"

__all__ = ["HANDLERS", "Cancelled", "Handler", "JobFailed", "Progress"]
