"""One `run` for every thesis problem: models, mesh refinement, audit, derived outputs, summary.

The refinement loop is the engine's (`worker.ocp.solve_refined`, rule and mesh sequence in
worker/ocp/mesh.py) with the problem settings' `SolverSettings`; `ProblemHooks` adds:
- loop-band continuation: with several meshes, the first one of a problem with loop
  constraints uses the looser band `continuation_loop_tol` (default 1 mm), every later mesh
  the tight one. On a coarse mesh the ±0.05 mm band is close to inconsistent with the
  discretised dynamics and IPOPT stalls in a poor local optimum (ocp README, "Findings").
  Minimal-coordinate models (worker.sim.reduced) have no loop band: every mesh is tight.
- the checks of issue 4 in the convergence rule: the fine-sampled loop error is compared with
  path_tol, and a mesh whose work-energy audit is flagged (it creates energy) is not converged.
- progress events for the job service (see `worker.problems.entry.run_problem`).
- warm starts from the solution store (`store.py`): each mesh starts from the nearest stored
  solution of the same NLP (with its multipliers) when there is one close enough, and every
  mesh IPOPT solved is kept for later jobs.
- the bounds an answer rides (summary["bounds_active"], bounds.py), for every problem and
  for the preliminary answer alike (both are summarised by `finish`).
- a preliminary answer: with several meshes, the first mesh's result is handed to
  `preliminary` (saved and announced by the job service) as soon as it exists, marked
  `summary.preliminary = true`; the converged answer replaces it.
A problem module supplies only what differs (`ProblemDefinition`): its models, `build`, the
mesh per phase and its summary fields.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from worker.ocp import (
    OCP,
    Cancelled,
    Guess,
    IterationInfo,
    MeshCheck,
    RefinementHooks,
    Solution,
    Stage,
    solve_refined,
)
from worker.ocp.result import code_version, read_json, write_frames, write_json
from worker.ocp.transcription import nlp_signature
from worker.sim import build_model
from worker.sim.multibody import MultibodyModel

from .audit import derived_frame, energy_audit, loop_error
from .bounds import bounds_active
from .contract import LOOP_TOL
from .phase import PhaseSpec, prescale_guess_torques
from .points import points_frame
from .store import SolutionStore, features, store_key, structure

ProgressFn = Callable[[dict], None]

__all__ = [
    "BuiltProblem",
    "Cancelled",
    "ProblemDefinition",
    "ProblemHooks",
    "ProblemResult",
    "check_model",
    "run",
    "settings_model",
]


def check_model(name: str, allowed: tuple[str, ...]) -> None:
    if name not in allowed:
        raise ValueError(f"model must be one of {allowed}, not {name!r}")


def settings_model(settings) -> MultibodyModel:
    """The model `settings.model` of the settings' athlete and bicycle."""
    return build_model(settings.model, settings.make_athlete(), settings.make_bicycle())


@dataclass
class BuiltProblem:
    """An engine OCP with what the result layer needs to interpret it."""

    kind: str
    ocp: OCP
    specs: dict[str, PhaseSpec]  # phase name -> spec (model, p_map)
    guess: Guess
    p_model: dict[str, np.ndarray]  # default model parameter vectors (for p_map numerics)

    def __post_init__(self) -> None:
        # generated guesses carry applied torques (inverse dynamics); the torque state of the
        # thesis's pre-scaled model is T_pre (phase.prescale_guess_torques)
        for name, pg in self.guess.phases.items():
            values = dict(pg.values)
            prescale_guess_torques(values, self.specs[name], self.p_model[name], pg.t)
            pg.values = values

    @property
    def has_loops(self) -> bool:
        return any(spec.model.n_c for spec in self.specs.values())

    @property
    def loop_tol(self) -> float:
        """The loop-closure band (m) of the phases with loop constraints; LOOP_TOL, the target
        band, when there are none."""
        return next((sp.loop_tol for sp in self.specs.values() if sp.model.n_c), LOOP_TOL)


@dataclass(frozen=True)
class ProblemDefinition:
    """What distinguishes one thesis problem for `run`."""

    kind: str
    settings: type  # its settings class (worker.problems.contract)
    models: Callable[[Any], Any]  # settings -> the model(s) `build` takes, built once per run
    # (settings, models, loop_tol) -> BuiltProblem; loop_tol None: the problem's own band
    build: Callable[[Any, Any, float | None], BuiltProblem]
    # (settings, solution, derived frames by phase) -> the problem's own summary fields
    summarize: Callable[[Any, Solution, dict[str, pd.DataFrame]], dict]
    # (settings, n) -> intervals per phase of the mesh with n intervals; None: n in every phase
    mesh: Callable[[Any, int], dict[str, int]] | None = None
    # (settings, solution, built) -> the model posed at the measured trial's coordinates
    # (points.measured_frame), for the viewer's ghost figure; None: no measured trial
    ghost: Callable[[Any, Solution, BuiltProblem], pd.DataFrame] | None = None
    # settings -> the settings of the second start (a perturbed guess; solver.second_start);
    # None: the problem has one natural start (e.g. a tracking fit starts from its trial)
    second_start: Callable[[Any], Any] | None = None


class ProblemHooks(RefinementHooks):
    """The thesis problems' parts of the refinement loop (module docstring). Keeps the last
    mesh's BuiltProblem and work-energy audit for `finish`."""

    rule = (
        "objective change < {objective_rtol} between consecutive tight-band meshes, "
        "fine-sampled loop error <= {path_tol} m, IPOPT success, work-energy audit not flagged"
    )
    converged_reason = "objective change, loop error and audit within tolerance"
    error_rule = (
        "largest relative local error <= {defect_tol} on a tight-band mesh, fine-sampled loop "
        "error <= {path_tol} m, IPOPT success, work-energy audit not flagged"
    )
    error_reason = "local error, loop error and audit within tolerance"

    def __init__(
        self,
        problem: ProblemDefinition,
        settings,
        models,
        progress: ProgressFn | None,
        store: SolutionStore | None = None,
        preliminary: Callable[[ProblemResult], None] | None = None,
    ) -> None:
        super().__init__()
        self.problem, self.settings, self.models = problem, settings, models
        self.progress = progress
        self.n_meshes = settings.solver.n_meshes
        self.built: BuiltProblem | None = None
        self.audit: dict | None = None
        self.store, self.preliminary = store, preliminary
        self.one_start = problem.second_start is None  # e.g. a tracking fit: its trial
        raw = settings.to_dict()
        self.features, self.structure = features(raw), structure(raw)
        self.warm: dict | None = None  # the current mesh's stored start, for its record
        self.key: str | None = None  # the current mesh's store key
        self.t_start = time.perf_counter()

    def stage(self, relax: bool) -> Stage:
        loose = self.settings.continuation_loop_tol if relax else None
        self.loose = loose
        self.built = self.problem.build(self.settings, self.models, loose)
        relaxed = loose is not None and self.built.has_loops
        return Stage(self.built.ocp, self.built.guess, relaxed)

    def mesh(self, n: int) -> int | dict[str, int]:
        return n if self.problem.mesh is None else self.problem.mesh(self.settings, n)

    def check(self, solution: Solution) -> MeshCheck:
        sv, specs = self.settings.solver, self.built.specs
        lerr = loop_error(solution, specs)
        self.audit = energy_audit(solution, specs, sv.audit_rtol, sv.n_audit)
        record = {
            "loop_tol": self.built.loop_tol,
            "max_loop_error": lerr,
            "audit_positive_gap": self.audit["positive_gap"],
            "audit_flagged": self.audit["flagged"],
            "warm_start": self.warm,
        }
        return MeshCheck(lerr, self.audit["flagged"], record)

    def start(self, mesh_index: int, ocp: OCP, mesh, start: Guess | None) -> Guess | None:
        """The nearest stored solution of this NLP if the store has one close enough."""
        self.warm = None
        if self.store is None or not self.settings.solver.warm_start_store:
            return start
        signature = nlp_signature(ocp, mesh, self.settings.solver.scheme)
        self.key = store_key(self.problem.kind, self.structure, signature)
        hit = self.store.nearest(self.key, self.features)
        if hit is None:
            return start
        self.warm = {"distance": hit.distance, "stored_objective": hit.objective}
        nlp = {"signature": signature, "w": hit.w, "lam_x": hit.lam_x, "lam_g": hit.lam_g}
        return Guess(nlp=nlp)

    def second_guess(self) -> Guess | None:
        """The guess of the problem's perturbed settings (ProblemDefinition.second_start)."""
        if self.problem.second_start is None:
            return None
        other = self.problem.second_start(self.settings)
        return self.problem.build(other, self.models, self.loose).guess

    def solved(self, mesh_index: int, solution: Solution, record: dict) -> None:
        # a flagged mesh is no answer but still a good start: kept too (bench_store.py: the
        # 50-interval mesh of the default athlete is often flagged, and it is the first start)
        if self.store is not None and solution.success:
            nlp = solution._nlp
            if nlp is not None and self.key is not None:
                self.store.put(self.key, self.features, nlp, solution.objective)
        if self.preliminary is not None and mesh_index == 0 and self.n_meshes > 1:
            solution.convergence = {
                "converged": False,
                "preliminary": True,
                "reason": f"preliminary: mesh 1 of up to {self.n_meshes}, refinement running",
                "meshes": [record],
                "t_total": time.perf_counter() - self.t_start,
                "rule": self.rule_for(self.settings.solver),
            }
            pr = finish(self.problem, self.settings, solution, self.built, self.audit)
            pr.summary["preliminary"] = True
            self.preliminary(pr)
            solution.convergence = None

    def interval_errors(self, solution: Solution) -> dict[str, np.ndarray] | None:
        """A flagged audit's intervals: each one's positive work-energy gap against an equal
        share of the threshold (sum of positive gaps <= audit_rtol · total work), so the
        intervals that create the energy are split (error refinement)."""
        audit = self.audit
        if audit is None or not audit["flagged"]:
            return None
        gaps = {
            name: np.maximum(np.asarray(a["gap"]), 0.0) for name, a in audit["per_phase"].items()
        }
        share = audit["threshold"] / max(sum(len(g) for g in gaps.values()), 1)
        return {name: g / share for name, g in gaps.items()} if share > 0 else None

    def building(self, mesh_index: int, n_intervals: int) -> None:
        if self.progress is not None:  # NLP construction; the first one may compile C
            self.progress(
                {
                    "stage": "building",
                    "mesh_step": mesh_index,
                    "n_intervals": n_intervals,
                    "percent": 100.0 * mesh_index / self.n_meshes,
                }
            )

    def iteration_callback(self) -> Callable[[IterationInfo], None] | None:
        """Progress after every IPOPT iteration (None without a progress function)."""
        progress = self.progress
        if progress is None:
            return None
        n_meshes, max_iter = self.n_meshes, self.settings.solver.max_iter

        def cb(info: IterationInfo) -> None:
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


@dataclass
class ProblemResult:
    """Engine Solution + derived outputs + audit + convergence + summary (see `save`)."""

    kind: str
    result: Solution
    derived: dict[str, pd.DataFrame]
    audit: dict
    convergence: dict
    summary: dict
    settings: dict
    version: str = field(default_factory=code_version)
    # points.parquet (and points_measured.parquet for a tracking fit): see worker.problems.points
    points: dict[str, pd.DataFrame] = field(default_factory=dict)

    @classmethod
    def load(cls, directory: str | Path) -> ProblemResult:
        d = Path(directory)
        meta = read_json(d / "problem.json")
        return cls(
            meta["kind"],
            Solution.load(d),
            {n: pd.read_parquet(d / f) for n, f in meta["derived_files"].items()},
            meta["audit"],
            meta["convergence"],
            meta["summary"],
            meta["settings"],
            meta["version"],
            {n: pd.read_parquet(d / f"{n}.parquet") for n in meta.get("points_files", [])},
        )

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
            "points_files": list(self.points),
        }

    def save(self, directory: str | Path) -> Path:
        """dir/metadata.json + trajectory_<phase>.parquet (engine layout, worker.ocp.result),
        dir/derived_<phase>.parquet (model outputs at the collocation points) and
        dir/problem.json (kind, exact settings, code version, summary, audit, convergence)."""
        d = self.result.save(directory)
        write_frames(d, "derived", self.derived)
        for name, frame in self.points.items():
            frame.to_parquet(d / f"{name}.parquet", index=False)
        write_json(d / "problem.json", self.metadata())
        return d


def run(
    problem: ProblemDefinition,
    settings,
    progress: ProgressFn | None = None,
    models=None,
    store: SolutionStore | None = None,
    preliminary: Callable[[ProblemResult], None] | None = None,
) -> ProblemResult:
    """Solve `problem` with `settings` (mesh refinement with loop-band continuation), audit,
    summarise. models: as `problem.models(settings)` builds them (e.g. to reuse them).
    store: warm starts from, and keeps, solved meshes; preliminary: receives the first mesh's
    result when more meshes follow (module docstring).
    progress: {"stage": "building", mesh_step, n_intervals, percent} before each NLP build and
    {iteration, objective, inf_pr, mesh_step, n_intervals, percent} after each iteration;
    raising Cancelled from it stops the solve (the exception propagates)."""
    hooks = ProblemHooks(
        problem, settings, models or problem.models(settings), progress, store, preliminary
    )
    solution = solve_refined(
        hooks,
        settings.solver,
        callback=hooks.iteration_callback(),
        saved_settings=settings.to_dict(),
    )
    return finish(problem, settings, solution, hooks.built, hooks.audit)


def finish(
    problem: ProblemDefinition, settings, solution: Solution, built: BuiltProblem, audit: dict
) -> ProblemResult:
    """Derived outputs and the summary of a solved problem (`audit`: its last mesh's)."""
    p = np.array(list(solution.parameters.values()), float)
    derived = {}
    for name, spec in built.specs.items():
        tr = solution.phases[name]
        cols = [*tr.states, *tr.controls, *tr.algebraics]
        derived[name] = derived_frame(spec, tr.frame[cols].to_numpy().T, p, tr.t)
    report = solution.convergence
    meshes = report["meshes"]
    last = meshes[-1]
    summary = {
        "problem": problem.kind,
        "objective": solution.objective,
        "status": solution.stats["status"],
        "success": solution.success,
        "iterations": solution.stats["iterations"],
        "iterations_total": sum(m["iterations"] for m in meshes),
        "t_build": sum(m["t_build"] for m in meshes),
        "t_solve": sum(m["t_solve"] for m in meshes),
        "t_total": report["t_total"],
        "mesh": last["n_intervals"],
        "scheme": solution.scheme,
        "converged": report["converged"],
        "max_loop_error": last["max_loop_error"],
        "audit_total_gap": audit["total_gap"],
        "audit_positive_gap": audit["positive_gap"],
        "audit_flagged": audit["flagged"],
        "parameters": dict(solution.parameters),
        # both starts of the first mesh, the spread of their objectives (worker/ocp/mesh.py)
        "robustness": meshes[0].get("second_start"),
        # the state, control and path bounds the answer rides (worker/problems/bounds.py)
        "bounds_active": bounds_active(built, solution, settings),
        "timings": solution.stats.get("timings", {}),
    }
    summary.update(problem.summarize(settings, solution, derived))
    summary["optimal"] = bool(solution.success and not audit["flagged"])
    points = {}
    if solution.can_sample:
        points["points"] = points_frame(built.specs, solution, settings.make_bicycle())
        ghost = problem.ghost(settings, solution, built) if problem.ghost else None
        if ghost is not None:
            points["points_measured"] = ghost
    return ProblemResult(
        problem.kind, solution, derived, audit, report, summary, settings.to_dict(), points=points
    )
