"""Mesh refinement with warm starts until the answer stops depending on the mesh."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np

from .guess import Guess
from .interpolation import HERMITE_SIMPSON
from .ipopt import IpoptOptions, ProgressCallback
from .problem import OCP
from .result import Result
from .solve import Solver
from .transcription import uniform_mesh


@dataclass
class RefinementSettings:
    """Stopping rule: relative objective change between consecutive meshes < objective_rtol
    AND fine-sampled max path-constraint violation <= path_tol (user units, e.g. 0.05e-3 m)
    AND (if given) max dynamics-defect estimate <= defect_tol AND IPOPT succeeded.

    strategy "double" splits every interval; "error" splits the intervals whose defect
    estimate exceeds max(defect_tol, error_fraction * largest) or whose path violation
    exceeds path_tol (falls back to doubling when none qualifies)."""

    objective_rtol: float = 1e-3
    path_tol: float = 1e-6
    defect_tol: float | None = None
    max_meshes: int = 5
    max_intervals: int = 2000  # per phase
    strategy: str = "double"
    error_fraction: float = 0.1
    objective_floor: float = 1e-8  # absolute scale for objectives near zero


@dataclass
class MeshRecord:
    mesh_index: int
    n_intervals: dict[str, int]
    objective: float
    iterations: int
    status: str
    success: bool
    max_path_violation: float
    max_defect: float
    max_algebraic_residual: float
    objective_change: float | None
    t_build: float
    t_solve: float


@dataclass
class ConvergenceReport:
    converged: bool
    reason: str
    meshes: list[MeshRecord] = field(default_factory=list)
    t_total: float = 0.0

    def to_dict(self) -> dict:
        return asdict(self)


def refine_mesh(tau: np.ndarray, split: np.ndarray) -> np.ndarray:
    """Insert the midpoint of every interval flagged in `split`."""
    mids = 0.5 * (tau[:-1] + tau[1:])[split]
    return np.unique(np.concatenate([tau, mids]))


def solve_refined(
    ocp: OCP,
    mesh: int | dict = 10,
    scheme: str = HERMITE_SIMPSON,
    guess: Guess | None = None,
    options: IpoptOptions | None = None,
    callback: ProgressCallback | None = None,
    refinement: RefinementSettings | None = None,
    map_mode: str = "serial",
    settings: dict | None = None,
    jit: bool = False,
) -> Result:
    """Solve on `mesh`, then refine with warm starts until `refinement`'s rule holds.
    Returns the last mesh's Result with `convergence` filled in (ConvergenceReport dict)."""
    rs = refinement or RefinementSettings()
    t_start = time.perf_counter()
    tau = {
        ph.name: uniform_mesh(mesh[ph.name] if isinstance(mesh, dict) else mesh)
        for ph in ocp.phases
    }
    report = ConvergenceReport(converged=False, reason="max_meshes reached")
    prev: Result | None = None
    result: Result | None = None
    solver = Solver(ocp, scheme, options, callback, map_mode, jit=jit)
    for k in range(rs.max_meshes):
        start = guess if prev is None else prev.to_guess()
        result = solver.solve(dict(tau), start, mesh_index=k, settings=settings)
        acc, st = result.accuracy, result.stats
        change = None
        if prev is not None:
            change = abs(result.objective - prev.objective) / max(
                abs(result.objective), rs.objective_floor
            )
        report.meshes.append(
            MeshRecord(
                k,
                {n: len(t) - 1 for n, t in tau.items()},
                result.objective,
                st["iterations"],
                st["status"],
                st["success"],
                acc["max_path_violation"],
                acc["max_defect"],
                acc["max_algebraic_residual"],
                change,
                st["t_build"],
                st["t_solve"],
            )
        )
        if st["cancelled"]:
            report.reason = "cancelled"
            break
        ok_defect = rs.defect_tol is None or acc["max_defect"] <= rs.defect_tol
        ok_path = acc["max_path_violation"] <= rs.path_tol
        if (
            st["success"]
            and change is not None
            and change < rs.objective_rtol
            and ok_path
            and ok_defect
        ):
            report.converged, report.reason = (
                True,
                "objective change, path and defect within tolerance",
            )
            break
        new_tau = {}
        for ph in ocp.phases:
            t = tau[ph.name]
            per = acc["per_phase"][ph.name]
            if rs.strategy == "error":
                d, v = np.asarray(per["defect"]), np.asarray(per["path_violation"])
                thr = max(rs.defect_tol or 0.0, rs.error_fraction * d.max(initial=0.0))
                split = (d > thr) | (v > rs.path_tol)
                if not split.any():
                    split = np.ones(len(t) - 1, bool)
            else:
                split = np.ones(len(t) - 1, bool)
            new_tau[ph.name] = refine_mesh(t, split)
        if any(len(t) - 1 > rs.max_intervals for t in new_tau.values()):
            report.reason = "max_intervals reached"
            break
        tau, prev = new_tau, result
    report.t_total = time.perf_counter() - t_start
    result.convergence = report.to_dict()
    return result
