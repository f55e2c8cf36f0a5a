"""Transcription, IPOPT and mesh-refinement settings of a simulation (`settings.solver`)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_serializer, model_validator

from .base import Contract
from .ipopt import IpoptNumericOptions

LOOP_TOL = 5e-5  # m, ±0.05 mm pedal-pin loop-closure band (issue 4; thesis Fig. B.3: 0.6 mm)
# Largest mesh a job may reach (per phase, after refinement): bounds the worker's memory and
# time. Measured (bench/bench_memory.py, 2026-12-18, 2 cores / 24 GiB): a solve on 1600
# intervals peaks at 0.82 GB (ergometer predictive) and 2.7 GB (standing start, 1600 + 320),
# 7 % and 22 % of the default per-job limit (JOB_MEMORY_LIMIT_MB: half the memory); building
# it and 3 iterations take ~200 s, so time, not memory, is what this bound holds.
MAX_INTERVALS = 1600


class SolverSettings(Contract):
    """mesh: intervals of the first mesh (per phase for the standing start: `mesh` is the
    launch phase, `mesh_gate` in the problem settings the pre-launch); refinement doubles the
    mesh, warm-started, until two consecutive meshes' objectives differ by < objective_rtol,
    the fine-sampled loop error is <= path_tol, IPOPT succeeded and the work-energy audit does
    not flag the mesh, or max_meshes is reached. audit_rtol: the audit flags a result when the
    energy created by the discretisation (sum of positive per-interval gaps) exceeds this
    fraction of the total absolute work (worker/problems/audit.py)."""

    scheme: Literal["hermite-simpson", "trapezoidal"] = "hermite-simpson"
    mesh: int = Field(100, ge=4, le=MAX_INTERVALS, description="intervals of the first mesh")
    refine: bool = Field(True, description="refine the mesh until converged")
    max_meshes: int = Field(3, ge=1, le=6, description="meshes of the refinement sequence")
    objective_rtol: float = Field(1e-3, gt=0, le=0.1, description="relative objective change")
    path_tol: float = Field(LOOP_TOL, gt=0, le=1e-2, description="m, fine-sampled loop error")
    tol: float = Field(1e-6, ge=1e-12, le=1e-2, description="IPOPT tol")
    constr_viol_tol: float = Field(1e-6, ge=1e-12, le=1e-2, description="IPOPT constr_viol_tol")
    max_iter: int = Field(1000, ge=1, le=10_000, description="IPOPT iterations per mesh")
    max_cpu_time: float | None = Field(None, ge=1.0, le=86_400, description="s per mesh (IPOPT)")
    jit: bool = Field(
        True,
        description="compile the interval functions and their derivatives to C (gcc, cached "
        "on disk); off, or without a C compiler, or STARTLAB_JIT=0: CasADi's VM",
    )
    warm_mu_init: float | None = Field(
        None,
        ge=1e-11,
        le=1.0,
        description="IPOPT mu_init on warm-started meshes; read only with mu_strategy "
        "'monotone' (ipopt_extra)",
    )
    ipopt_extra: IpoptNumericOptions = Field(
        default_factory=IpoptNumericOptions,
        description="numerical IPOPT options (an allow-list with IPOPT's ranges)",
    )
    threads: int = Field(
        1, ge=1, le=8, description="threads evaluating the per-interval functions (IPOPT serial)"
    )
    audit_rtol: float = Field(0.01, gt=0, le=1.0, description="work-energy audit threshold")
    n_audit: int = Field(10, ge=2, le=50, description="fine samples per interval for the audit")
    # The dual blow-up guard: when IPOPT's dual infeasibility stays above guard_inf_du for
    # guard_iterations consecutive iterations, the mesh is re-solved from the same start with
    # ipopt mu_max = guard_mu_max (worker/ocp/README.md, "dual blow-up"). None: no guard.
    guard_inf_du: float | None = Field(
        1e8, gt=0.0, le=1e20, description="dual infeasibility that, sustained, trips the guard"
    )
    guard_iterations: int = Field(20, ge=1, le=1000, description="iterations above the threshold")
    guard_mu_max: float = Field(1.0, gt=0, le=1e6, description="IPOPT mu_max of the retry")
    second_start: bool = Field(
        True,
        description="solve the first mesh a second time from a perturbed guess on the second "
        "core and refine the better answer; the result reports both (robustness)",
    )
    solve_ahead: bool = Field(
        True,
        description="use the second core ahead of the job (doubling refinement): when the first "
        "mesh starts from a stored solution, solve the finest mesh from its own stored start "
        "meanwhile; when it has a second start, refine the main answer while that runs",
    )
    carry_multipliers: bool = Field(
        True,
        description="start each refined mesh from the last mesh's multipliers too, mapped onto "
        "the new intervals (IPOPT warm start), not from its point alone",
    )
    refinement: Literal["error", "doubling"] = Field(
        "doubling",
        description="error: a mesh is accepted when its largest relative local error is <= "
        "defect_tol, and the next mesh splits only the intervals over it; doubling: every "
        "interval is halved until two meshes' objectives agree within objective_rtol",
    )
    defect_tol: float = Field(
        1e-2,
        gt=0,
        le=1.0,
        description="largest relative local error of an accepted mesh (error refinement): "
        "h·max|x'−f|/(1+max|x|) per interval",
    )
    warm_start_store: bool = Field(
        True,
        description="start each mesh from the nearest stored solution of the same problem "
        "(the team's earlier results) when one is close enough",
    )

    @field_serializer("ipopt_extra")
    def _set_options(self, v: IpoptNumericOptions) -> dict:
        return v.model_dump(exclude_none=True)

    @model_validator(mode="after")
    def _finest_mesh(self) -> SolverSettings:
        finest = self.finest_mesh(self.mesh)
        if finest > MAX_INTERVALS:
            raise ValueError(
                f"mesh {self.mesh} refined {self.n_meshes - 1} times reaches {finest} "
                f"intervals; at most {MAX_INTERVALS} (lower mesh or max_meshes)"
            )
        return self

    @property
    def max_intervals(self) -> int:
        return MAX_INTERVALS

    @property
    def n_meshes(self) -> int:
        return max(1, self.max_meshes if self.refine else 1)

    def finest_mesh(self, first: int) -> int:
        """Intervals of the last mesh of the sequence that starts at `first`."""
        return first * 2 ** (self.n_meshes - 1)

    def ipopt_extra_options(self) -> dict:
        """The set `ipopt_extra` options as IPOPT option names and values."""
        return self.ipopt_extra.model_dump(exclude_none=True)
