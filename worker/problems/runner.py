"""Solve a built problem with mesh (and loop-tolerance) continuation, then audit it.

Mesh sequence: solver.mesh, then doubled (warm-started from the previous solution through
the scheme's own interpolating polynomials) up to solver.max_meshes meshes. The first mesh
may use a looser loop-closure band (`continuation_loop_tol`, default 1 mm): on a coarse mesh
the ±0.05 mm band is close to inconsistent with the discretised dynamics and IPOPT stalled
in a poor local optimum (ergometer, 100 Hermite-Simpson intervals: θ_f 49.8 rad with the
tight band against 78.4 rad loose, see bench/bench_problems.py); every later mesh uses the
tight band. Convergence (issue 4): two consecutive tight-band meshes whose objectives differ
by < objective_rtol, fine-sampled loop error <= path_tol, IPOPT success on the last mesh and
a work-energy audit that does not flag it (a mesh that creates energy is not converged).
Minimal-coordinate models (worker.sim.reduced) have no loop band: every mesh is tight.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from worker.ocp import Cancelled, IpoptOptions, IterationInfo, Result, solve
from worker.ocp.result import code_version, jsonable

from .audit import derived_frame, energy_audit, loop_error
from .phase import LOOP_TOL

ProgressFn = Callable[[dict], None]

__all__ = ["Cancelled", "ProblemResult", "solve_continuation"]


@dataclass
class ProblemResult:
    """Engine Result + derived outputs + audit + convergence + summary (see `save`)."""

    kind: str
    result: Result
    derived: dict[str, pd.DataFrame]
    audit: dict
    convergence: dict
    summary: dict
    settings: dict
    version: str = field(default_factory=code_version)

    @property
    def flagged(self) -> bool:
        return bool(self.audit.get("flagged", True))

    def metadata(self) -> dict:
        return {
            "format": "startlab-problem-result/1",
            "kind": self.kind,
            "version": self.version,
            "settings": self.settings,
            "summary": self.summary,
            "audit": self.audit,
            "convergence": self.convergence,
            "derived_files": {n: f"derived_{n}.parquet" for n in self.derived},
        }

    def save(self, directory: str | Path) -> Path:
        """dir/metadata.json + trajectory_<phase>.parquet (engine layout, worker.ocp.result),
        dir/derived_<phase>.parquet (model outputs at the collocation points) and
        dir/problem.json (kind, exact settings, code version, summary, audit, convergence)."""
        d = Path(directory)
        self.result.save(d)
        for name, fr in self.derived.items():
            fr.to_parquet(d / f"derived_{name}.parquet", index=False)
        (d / "problem.json").write_text(json.dumps(jsonable(self.metadata()), indent=2))
        return d

    @classmethod
    def load(cls, directory: str | Path) -> ProblemResult:
        d = Path(directory)
        meta = json.loads((d / "problem.json").read_text())
        res = Result.load(d)
        derived = {n: pd.read_parquet(d / f) for n, f in meta["derived_files"].items()}
        return cls(
            meta["kind"],
            res,
            derived,
            meta["audit"],
            meta["convergence"],
            meta["summary"],
            meta["settings"],
            meta["version"],
        )


def _progress_adapter(progress: ProgressFn | None, n_meshes: int, max_iter: int):
    if progress is None:
        return None

    def cb(info: IterationInfo):
        frac = min(info.iteration / max(max_iter, 1), 0.99)
        progress(
            {
                "iteration": int(info.iteration),
                "objective": float(info.objective),  # problem units (engine unscales)
                "inf_pr": float(info.inf_pr),
                "mesh_step": int(info.mesh_index),
                "n_intervals": int(info.n_intervals),
                "percent": 100.0 * (info.mesh_index + frac) / n_meshes,
            }
        )

    return cb


class DualBlowupGuard:
    """Iteration callback part: False (stop) once the dual infeasibility has stayed above
    `threshold` for `patience` consecutive iterations (SolverSettings.guard_inf_du)."""

    def __init__(self, threshold: float, patience: int) -> None:
        self.threshold, self.patience = threshold, patience
        self.run, self.tripped_at = 0, None

    def __call__(self, info: IterationInfo) -> bool:
        self.run = self.run + 1 if info.inf_du > self.threshold else 0
        if self.run >= self.patience:
            self.tripped_at = info.iteration
            return False
        return True


def _with_guard(cb, guard: DualBlowupGuard | None):
    if guard is None:
        return cb

    def both(info: IterationInfo):
        if not guard(info):
            return False
        return cb(info) if cb is not None else None

    return both


def solve_continuation(
    build: Callable[[float], object],
    solver,
    progress: ProgressFn | None = None,
    settings: dict | None = None,
    guess=None,
    continuation_loop_tol: float | None = 1e-3,
    mesh_of: Callable[[int], object] | None = None,
) -> tuple[Result, object, dict]:
    """build(loop_tol) -> BuiltProblem; returns (last Result, its BuiltProblem, report)."""
    t_start = time.perf_counter()
    records, prev, prev_tight = [], None, None
    converged, reason = False, "max_meshes reached"
    result, built = None, None
    n_meshes = max(1, solver.max_meshes if solver.refine else 1)
    for k in range(n_meshes):
        opts = IpoptOptions(
            tol=solver.tol,
            constr_viol_tol=solver.constr_viol_tol,
            max_iter=solver.max_iter,
            max_cpu_time=solver.max_cpu_time,
            mu_init=solver.warm_mu_init if k > 0 else None,
            extra=dict(solver.ipopt_extra),
        )
        n = solver.mesh * 2**k
        tight = not (k == 0 and n_meshes > 1 and continuation_loop_tol is not None)
        tol = LOOP_TOL if tight else float(continuation_loop_tol)
        t0 = time.perf_counter()
        built = build(tol)
        t_model = time.perf_counter() - t0
        if all(spec.model.n_c == 0 for spec in built.specs.values()):
            tight, tol = True, LOOP_TOL  # no loop band to relax (minimal coordinates)
        cb = _progress_adapter(progress, n_meshes, solver.max_iter)
        g = (guess or built.guess) if prev is None else prev.to_guess()
        mesh = mesh_of(n) if mesh_of is not None else n
        if progress is not None:  # NLP construction; the first one may compile C for a minute
            n_int = sum(_n_int(mesh, ph.name) for ph in built.ocp.phases)
            progress(
                {
                    "stage": "building",
                    "mesh_step": k,
                    "n_intervals": n_int,
                    "percent": 100.0 * k / n_meshes,
                }
            )
        guard = (
            DualBlowupGuard(solver.guard_inf_du, solver.guard_iterations)
            if solver.guard_inf_du is not None
            else None
        )

        common = {
            "settings": settings,
            "mesh_index": k,
            "map_mode": "thread" if solver.threads > 1 else "serial",
            "n_threads": solver.threads,
            "jit": solver.jit,
        }
        result = solve(built.ocp, mesh, solver.scheme, g, opts, _with_guard(cb, guard), **common)
        guard_note, t_lost = None, 0.0
        if guard is not None and guard.tripped_at is not None:
            guard_note = (
                f"dual infeasibility > {solver.guard_inf_du:g} for {solver.guard_iterations} "
                f"iterations (stopped at iteration {guard.tripped_at}); re-solved with mu_max "
                f"{solver.guard_mu_max:g}"
            )
            t_lost = result.stats["t_build"] + result.stats["t_solve"]
            retry = replace(opts, extra={**opts.extra, "mu_max": solver.guard_mu_max})
            result = solve(built.ocp, mesh, solver.scheme, g, retry, cb, **common)
        st = result.stats
        lerr = loop_error(result, built.specs)
        aud = energy_audit(result, built.specs, solver.audit_rtol, solver.n_audit)
        change = None
        if tight and prev_tight is not None:
            change = abs(result.objective - prev_tight.objective) / max(abs(result.objective), 1e-8)
        records.append(
            {
                "mesh_index": k,
                "n_intervals": {ph.name: _n_int(mesh, ph.name) for ph in built.ocp.phases},
                "loop_tol": tol,
                "objective": result.objective,
                "iterations": st["iterations"],
                "status": st["status"],
                "success": st["success"],
                "max_loop_error": lerr,
                "max_defect": result.accuracy["max_defect"],
                "max_path_violation": result.accuracy["max_path_violation"],
                "objective_change": change,
                "audit_positive_gap": aud["positive_gap"],
                "audit_flagged": aud["flagged"],
                "t_build": st["t_build"] + t_model,
                "t_solve": st["t_solve"] + t_lost,  # a guarded mesh: both attempts
                "guard": guard_note,
            }
        )
        if st["cancelled"]:
            raise Cancelled(f"cancelled on mesh {k} after {st['iterations']} iterations")
        if (
            change is not None
            and change < solver.objective_rtol
            and lerr <= solver.path_tol
            and st["success"]
            and not aud["flagged"]
        ):
            converged, reason = True, "objective change, loop error and audit within tolerance"
            break
        prev = result
        if tight:
            prev_tight = result
    report = {
        "converged": converged,
        "reason": reason,
        "meshes": records,
        "t_total": time.perf_counter() - t_start,
        "rule": (
            f"objective change < {solver.objective_rtol} between consecutive tight-band meshes, "
            f"fine-sampled loop error <= {solver.path_tol} m, IPOPT success, "
            "work-energy audit not flagged"
        ),
    }
    result.convergence = report
    return result, built, report


def _n_int(mesh, name: str) -> int:
    if isinstance(mesh, dict):
        v = mesh[name]
        return int(v) if np.isscalar(v) else len(v) - 1
    return int(mesh)


def finish(kind: str, result: Result, built, report: dict, solver, settings: dict, summary_fn):
    """Derived outputs, audit and the summary of a solved problem."""
    p = np.array(list(result.parameters.values()), float)
    derived = {}
    for name, spec in built.specs.items():
        tr = result.phases[name]
        cols = [*tr.states, *tr.controls, *tr.algebraics]
        derived[name] = derived_frame(spec, tr.frame[cols].to_numpy().T, p, tr.t)
    audit = energy_audit(result, built.specs, solver.audit_rtol, solver.n_audit)
    last = report["meshes"][-1]
    summary = {
        "problem": kind,
        "objective": result.objective,
        "status": result.stats["status"],
        "success": result.success,
        "iterations": result.stats["iterations"],
        "iterations_total": sum(m["iterations"] for m in report["meshes"]),
        "t_build": sum(m["t_build"] for m in report["meshes"]),
        "t_solve": sum(m["t_solve"] for m in report["meshes"]),
        "t_total": report["t_total"],
        "mesh": last["n_intervals"],
        "scheme": result.scheme,
        "converged": report["converged"],
        "max_loop_error": last["max_loop_error"],
        "audit_total_gap": audit["total_gap"],
        "audit_positive_gap": audit["positive_gap"],
        "audit_flagged": audit["flagged"],
        "parameters": dict(result.parameters),
        "timings": result.stats.get("timings", {}),
    }
    summary.update(summary_fn(result, derived))
    summary["optimal"] = bool(result.success and not audit["flagged"])
    return ProblemResult(kind, result, derived, audit, report, summary, settings)
